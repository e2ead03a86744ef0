"""The model terms of the compiled ADMM: a program's coefficient tables, f_phi per step and
the drive power, both from :mod:`hybrid_em.fuel_rate` (compiled in
:mod:`hybrid_em.program_kernel`, the one definition the program's NumPy path mirrors).

The model is a per-step coefficient table (C_* rows, each coefficient contiguous over the
horizon so that the linear-map loops vectorise) and a table of scalars (S_* entries): two
arrays rather than a long tuple, which LLVM keeps in registers.
"""
from __future__ import annotations

import math

import numpy as np

from ...jit import kernel
from ...program import HorizonProgram
from ...program_kernel import drive_power, fuel_rate_terms

PARALLEL = 0
SERIES = 1
LINEAR = 2
"""Either architecture with linear motor, generator and fuel maps (kappa2 = nu2 = beta2 = 0):
f_phi = K + a_m * P_drv(m) - a_p * g^-1(P_b), separable in m and P_b (the Table I instances)."""

# Rows of the per-step coefficient table and entries of the scalar table of a model.
C_ETA2, C_ETA1, C_ETA0, C_FLOOR, C_K0, C_K1, C_K2, C_LIN_K, C_LIN_AM, C_LIN_AP = range(10)
COEF_ROWS = 10
S_ARCH, S_A_BAT, S_NU0, S_NU1, S_NU2, S_B0, S_B1, S_B2, S_SERIES = range(9)


ROOT_TABLE_AFTER = 4
"""Cuts of a mission program whose tables model_of builds from their own (compiled) bounds
before it builds the program's whole table and slices it: a cut's table is a few microseconds,
the whole program's bounds a Python pass over its horizon."""


def model_arrays(program: HorizonProgram) -> tuple[np.ndarray, np.ndarray]:
    """The coefficients f_phi needs for the compiled code: the per-step table (C_* rows) and
    the table of scalars (S_* entries)."""
    p = program
    nu0, nu1, nu2 = (float(c) for c in (p.generator_map.c0, p.generator_map.c1,
                                        p.generator_map.c2))
    b0, b1, b2 = (float(c) for c in (p.fuel_map.c0, p.fuel_map.c1, p.fuel_map.c2))
    series = p.architecture == "series"
    scal = np.array([PARALLEL, 1.0 / (p.voltage_v**2 / p.resistance_ohm * 1e-6), nu0, nu1,
                     nu2, b0, b1, b2, float(series)])
    d = p.drive
    motor = p.motor_map  # arrays of the horizon's length (HorizonProgram makes them so)
    coef = _table(d.eta2_mw_per_kg2, d.eta1_mw_per_kg, d.eta0_mw, p.bounds.floor_drive_power,
                  motor.c0, motor.c1, motor.c2, scal)
    return coef, scal


def model_of(program: HorizonProgram) -> tuple[np.ndarray, np.ndarray]:
    """:func:`model_arrays` of a program, kept in its mission's tables
    (``HorizonProgram.tables``): a shrinking-horizon program (``HorizonProgram.tail``) whose
    table is the same at every state (no windmilling: no step's drive-power floor depends on
    the mass) takes a contiguous copy of the columns of its mission program's table, the very
    numbers model_arrays would compute for it."""
    origin = program.origin
    if origin is not None and program.windmilling:
        return model_arrays(program)  # the floor depends on the state: no cut fits
    root, k = origin or (program, 0)
    key = (k, k + program.horizon)
    # The root's tables, which a tail's are (a tail's own cached_property not read: its first
    # read is a locked Python call, ~1 us of each MPC step's solve).
    models = root.tables.kernel_models
    model = models.get(key)
    if model is not None:
        return model
    root_model = models.get((0, root.horizon))
    if origin is not None and root_model is not None:
        coef, scal = root_model
        # A linear root has every step linear, so has every cut of it; otherwise a cut may
        # differ in its architecture code: rebuild it.
        if scal[S_ARCH] == LINEAR:
            # ndarray.copy is C-contiguous, at half np.ascontiguousarray's call cost.
            model = (coef[:, key[0]:key[1]].copy(), scal)
    elif origin is not None and len(models) >= ROOT_TABLE_AFTER:
        # The root's table once it has had a few cuts, then cuts of it (a root with a few
        # cuts, such as one a factor estimate makes per step, builds only those cuts'
        # tables: the root's bounds are then never computed).
        model_of(root)
        return model_of(program)
    if model is None:
        model = model_arrays(program)
    models[key] = model
    if key == (0, root.horizon) and model[1][S_ARCH] == LINEAR:
        # The whole table (a tail from step 0 has the root's own, as above).
        root.tables.linear_model = model
    return model


def model_source(program: HorizonProgram) -> tuple[np.ndarray, int, np.ndarray]:
    """Where warm.begin cuts a program's model from: (table, first step, scalars).

    A shrinking-horizon program of a mission whose whole table is built and linear (a cut of
    it is the cut's own table; see :func:`model_of`) takes that table and its first step in
    the mission, so that an MPC step makes no table of its own outside the compiled call;
    any other program its own model (:func:`model_of`) from step 0."""
    origin = program.origin
    if origin is not None and not program.windmilling:
        whole = origin[0].tables.linear_model
        if whole is not None:
            return whole[0], origin[1], whole[1]
    coef, scal = model_of(program)
    return coef, 0, scal


def linear_maps(program: HorizonProgram) -> bool:
    """Whether the kernel takes its linear-map path for this program."""
    return bool(model_arrays(program)[1][S_ARCH] == LINEAR)


@kernel()
def _table(eta2, eta1, eta0, floor, k0, k1, k2, scal):  # type: ignore[no-untyped-def]
    """The per-step table of model_arrays; sets scal's architecture code (LINEAR when the
    motor, generator and fuel maps are all linear)."""
    n = eta0.shape[0]
    nu0, nu1, b0, b1 = scal[S_NU0], scal[S_NU1], scal[S_B0], scal[S_B1]
    series = scal[S_SERIES] != 0.0
    linear = scal[S_B2] == 0.0 and (not series or scal[S_NU2] == 0.0)
    coef = np.empty((COEF_ROWS, n))
    for i in range(n):
        linear = linear and k2[i] == 0.0
        coef[C_ETA2, i] = eta2[i]
        coef[C_ETA1, i] = eta1[i]
        coef[C_ETA0, i] = eta0[i]
        coef[C_FLOOR, i] = 1.0 if floor[i] else 0.0
        coef[C_K0, i] = k0[i]
        coef[C_K1, i] = k1[i]
        coef[C_K2, i] = k2[i]
        if series:
            coef[C_LIN_K, i] = b0 + b1 * nu0 + b1 * nu1 * k0[i]
            coef[C_LIN_AM, i] = b1 * nu1 * k1[i]
            coef[C_LIN_AP, i] = b1 * nu1
        else:
            coef[C_LIN_K, i] = b0 + b1 * k0[i] / k1[i]
            coef[C_LIN_AM, i] = b1
            coef[C_LIN_AP, i] = b1 / k1[i]
    scal[S_ARCH] = LINEAR if linear else (SERIES if series else PARALLEL)
    return coef


@kernel(inline="always")
def row(model, i):  # type: ignore[no-untyped-def]
    """Step i's coefficients as a tuple of floats (C_* order). Hot helpers take this and
    scalars() rather than arrays: numba reference-counts array arguments of a helper with
    branches on every call (~90 ns here), which dominated the inner loops."""
    c = model[0]
    return (c[0, i], c[1, i], c[2, i], c[3, i], c[4, i], c[5, i], c[6, i], c[7, i], c[8, i],
            c[9, i])


@kernel(inline="always")
def scalars(model):  # type: ignore[no-untyped-def]
    """The model's scalar table as a tuple of floats (S_* order; see row)."""
    s = model[1]
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8])


@kernel(inline="always")
def drive(r, m):  # type: ignore[no-untyped-def]
    """(P_drv, dP_drv/dm, d2P_drv/dm2) at m of the step whose coefficients are r = row(...)."""
    return drive_power(r[C_ETA2], r[C_ETA1], r[C_ETA0], r[C_FLOOR] != 0.0, m)


@kernel(inline="always")
def drive_at(coef, i, m):  # type: ignore[no-untyped-def]
    """:func:`drive` of step i, read from the coefficient table (the stages' loops)."""
    return drive_power(coef[C_ETA2, i], coef[C_ETA1, i], coef[C_ETA0, i],
                       coef[C_FLOOR, i] != 0.0, m)


@kernel()
def terms(r, sc, m, pb):  # type: ignore[no-untyped-def]
    """(f, f_m, f_mm, f_p, f_pp) at (m, P_b) of the step whose coefficients are r = row(...).
    Not inlined by numba, which types an inlined copy at each of several dozen sites (a quarter
    of the first compile); LLVM inlines it where it is linked (the dual's search 1-2 % slower)."""
    d, d1, d2 = drive(r, m)
    a_bat = sc[S_A_BAT]
    arch = sc[S_ARCH]
    if arch == LINEAR:
        c = pb - a_bat * pb * pb
        c1 = 1.0 - 2.0 * a_bat * pb
        c2 = -2.0 * a_bat
        am = r[C_LIN_AM]
        ap = r[C_LIN_AP]
        return r[C_LIN_K] + am * d - ap * c, am * d1, am * d2, -ap * c1, -ap * c2
    return general_terms(arch == SERIES, d, d1, d2, pb, a_bat, r[C_K0], r[C_K1], r[C_K2],
                         sc[S_NU0], sc[S_NU1], sc[S_NU2], sc[S_B0], sc[S_B1], sc[S_B2])


@kernel()
def general_terms(series, d, d1, d2, pb, a_bat, k0, k1, k2, nu0, nu1, nu2, b0, b1,
                  b2):  # type: ignore[no-untyped-def]
    """fuel_rate_terms for maps that are not all linear, as one compiled function, out of
    line: terms, which LLVM inlines wherever f_phi is evaluated, stays small."""
    return fuel_rate_terms(series, d, d1, d2, pb, a_bat, k0, k1, k2, nu0, nu1, nu2, b0, b1, b2)


@kernel(inline="always")
def fphi_terms(model, i, m, pb):  # type: ignore[no-untyped-def]
    """(f, f_m, f_mm, f_p, f_pp) of step i at (m, P_b)."""
    return terms(row(model, i), scalars(model), m, pb)


@kernel(inline="always")
def fphi(model, i, m, pb):  # type: ignore[no-untyped-def]
    return fphi_terms(model, i, m, pb)[0]


@kernel(inline="always")
def power_at_rate(r, sc, m, target, p, lo, hi):  # type: ignore[no-untyped-def]
    """P_b in [lo, hi] with f_phi(m, P_b) = target (f_phi decreasing in P_b), Newton from p."""
    if sc[S_ARCH] == LINEAR:  # a_p (P - a_bat P^2) = f(m, 0) - target, the root below the peak
        ab = sc[S_A_BAT]
        rhs = (terms(r, sc, m, 0.0)[0] - target) / r[C_LIN_AP]
        disc = 1.0 - 4.0 * ab * rhs
        q = 2.0 * rhs / (1.0 + math.sqrt(disc)) if disc > 0.0 else 0.5 / ab
        return lo if q < lo else (hi if q > hi else q)
    return _power_at_rate_newton(r, sc, m, target, p, lo, hi)


@kernel()
def _power_at_rate_newton(r, sc, m, target, p, lo, hi):  # type: ignore[no-untyped-def]
    """power_at_rate's Newton search for maps that are not all linear, compiled once (not
    inlined at each of its sites)."""
    for _ in range(8):
        t = terms(r, sc, m, p)
        if t[3] >= 0.0:
            break
        q = p - (t[0] - target) / t[3]
        q = lo if q < lo else (hi if q > hi else q)
        if abs(q - p) <= 1e-13 * (1.0 + abs(p)):
            return q
        p = q
    return p
