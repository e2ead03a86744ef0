"""Campaigns: independent cases run in parallel, one result file per case, resumable.

Each case is a JSON spec (:mod:`hybrid_em.studies.cases`) with a key derived from its content.
Its record goes to ``OUT/cases/<key>.json`` as soon as it finishes (written whole, then renamed,
so a file is either absent or complete); a restarted campaign skips every case whose file is
there, so no finished case runs twice. A case that raises is recorded with its error and
traceback and the campaign goes on; an interrupt (Ctrl-C, a killed driver) loses only the cases
in flight.

Executors: a local process pool (default), the driver's own process (``serial``), or Dask
distributed: ``local`` starts a LocalCluster bound to 127.0.0.1 (its dashboard too), and
``tcp://HOST:PORT`` connects to a running scheduler. With a local executor the workers also
append ``start`` and ``end`` lines to ``OUT/executions.log``: an audit of what actually ran.

A user grid (``hybrid-em campaign GRID.yaml``) names the parameters and their values; the cases
are the Cartesian product (see :func:`grid_cases`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import os
import re
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..folders import check_folder_name

CASE_FORMAT = "hybrid-em/case-v1"
LOG_NAME = "executions.log"
SCHEDULERS = ("process", "serial", "local")
BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

Runner = Callable[[Mapping[str, Any]], dict[str, Any]]


class CampaignError(ValueError):
    """A campaign that cannot be set up (bad grid, bad scheduler); names the key and the rule."""


@dataclass(frozen=True)
class Case:
    """One unit of work: its key (file name) and the spec the runner takes."""

    key: str
    spec: dict[str, Any]


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def make_case(spec: Mapping[str, Any], slug: str = "case") -> Case:
    """A case whose key is a readable slug and a hash of the whole spec."""
    copy: dict[str, Any] = json.loads(_canonical(spec))  # tuples become lists, as in the file
    digest = hashlib.sha1(_canonical(copy).encode()).hexdigest()[:10]
    clean = re.sub(r"[^A-Za-z0-9_.=-]+", "_", slug).strip("_")[:60] or "case"
    return Case(f"{clean}-{digest}", copy)


@dataclass(frozen=True)
class CampaignSettings:
    """How a campaign runs."""

    scheduler: str = "process"
    """'process' (local pool), 'serial' (in the driver), 'local' (Dask LocalCluster on
    127.0.0.1) or a Dask scheduler address 'tcp://HOST:PORT'."""
    workers: int = 2
    """Worker processes (process pool, LocalCluster); ignored by 'serial' and remote Dask."""
    progress: bool = True
    """A tqdm bar on standard error."""
    retry_failed: bool = False
    """Run again the cases recorded as failed (finished ones are always skipped)."""

    def __post_init__(self) -> None:
        if self.scheduler not in SCHEDULERS and not self.scheduler.startswith("tcp://"):
            raise CampaignError(f"scheduler={self.scheduler!r}: must be one of "
                                f"{list(SCHEDULERS)} or a Dask address tcp://HOST:PORT")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or (
                self.workers < 1):
            raise CampaignError(f"workers={self.workers!r}: must be an integer >= 1")


@dataclass
class CampaignReport:
    """What a campaign run did; ``records`` holds every case's record, run now or before."""

    out_dir: Path
    records: dict[str, dict[str, Any]] = field(default_factory=dict)
    ran: int = 0
    skipped: int = 0
    failed: int = 0
    wall_time_s: float = 0.0

    def result(self, key: str) -> dict[str, Any] | None:
        rec = self.records.get(key)
        return rec["result"] if rec and rec.get("status") == "ok" else None


# --------------------------------------------------------------------------- worker side


def _log(path: str | None, line: str) -> None:
    if path is None:
        return
    try:  # one short write with O_APPEND: lines from concurrent workers do not interleave
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, (line + "\n").encode())
        finally:
            os.close(fd)
    except OSError:
        pass


def execute(key: str, spec: Mapping[str, Any], log_path: str | None = None,
            runner: Runner | None = None, out_dir: str | None = None) -> dict[str, Any]:
    """Run one case and return its record; an Exception becomes an error record.

    With ``out_dir`` (local executors) the worker writes the record file itself before it logs
    the end, so a case that finished is on disk even if the driver dies before it hears of it.
    """
    for var in BLAS_VARS:  # effective only where numpy is not loaded yet (fresh workers)
        os.environ.setdefault(var, "1")
    if runner is None:
        from .cases import run_case
        runner = run_case
    pid = os.getpid()
    _log(log_path, f"start\t{key}\t{pid}")
    t0 = time.perf_counter()
    record: dict[str, Any] = {"format": CASE_FORMAT, "key": key, "spec": dict(spec),
                              "worker_pid": pid}
    try:
        record.update(status="ok", result=runner(spec), error=None)
    except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
        record.update(status="error", result=None, error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc())
    record["elapsed_s"] = time.perf_counter() - t0
    if out_dir is not None:
        write_json(Path(out_dir) / "cases" / f"{key}.json", record, indent=None)
    _log(log_path, f"end\t{key}\t{pid}\t{record['status']}")
    return record


# --------------------------------------------------------------------------- driver side


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if hasattr(obj, "item"):  # numpy scalars
        return _json_safe(obj.item())
    return obj


def write_json(path: Path, doc: Any, indent: int | None = 1) -> None:
    """Write JSON whole, then rename: a reader sees the old file or the new, never a part.
    ``indent=None``: on one line (a case record: the C encoder, several times faster)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_json_safe(doc), indent=indent, allow_nan=False) + "\n",
                   encoding="utf-8")
    os.replace(tmp, path)


def read_record(path: Path) -> dict[str, Any] | None:
    """A case file's record, or None when it is missing or unreadable."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == CASE_FORMAT else None


def run_campaign(cases: Sequence[Case], out_dir: str | Path,
                 settings: CampaignSettings | None = None, runner: Runner | None = None,
                 desc: str = "cases") -> CampaignReport:
    """Run the cases not finished yet under ``out_dir``; return every case's record.

    ``runner`` replaces :func:`hybrid_em.studies.cases.run_case` (it must be importable by the
    workers: a module-level function). Local workers write each record as they finish it
    (remote ones return it and the driver writes it).
    """
    settings = settings or CampaignSettings()
    t0 = time.perf_counter()
    keys = [c.key for c in cases]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise CampaignError(f"case {dup}: listed twice (identical specs)")
    out = Path(out_dir)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    report = CampaignReport(out)
    todo: list[Case] = []
    for case in cases:
        rec = read_record(out / "cases" / f"{case.key}.json")
        if rec is not None and (rec["status"] == "ok" or not settings.retry_failed):
            report.records[case.key] = rec
            report.skipped += 1
        else:
            todo.append(case)
    remote = settings.scheduler.startswith("tcp://")
    log_path = None if remote else str((out / LOG_NAME).resolve())
    local_dir = None if remote else str(out.resolve())
    for var in BLAS_VARS:  # inherited by the workers started below
        os.environ.setdefault(var, "1")

    from tqdm import tqdm

    bar = tqdm(total=len(cases), initial=report.skipped, desc=desc, unit="case",
               file=sys.stderr, disable=not settings.progress, dynamic_ncols=True)

    def done(rec: dict[str, Any]) -> None:
        if remote:  # local workers wrote it themselves
            write_json(out / "cases" / f"{rec['key']}.json", rec, indent=None)
        report.records[rec["key"]] = rec
        report.ran += 1
        report.failed += rec["status"] != "ok"
        bar.update(1)
        if rec["status"] != "ok":
            bar.write(f"case {rec['key']} failed: {rec['error']}", file=sys.stderr)

    try:
        if todo:
            _DISPATCH["dask" if settings.scheduler in ("local",) or remote
                      else settings.scheduler](todo, settings, (log_path, local_dir), runner,
                                               done)
    finally:
        bar.close()
    report.failed = sum(r["status"] != "ok" for r in report.records.values())
    report.wall_time_s = time.perf_counter() - t0
    return report


Done = Callable[[dict[str, Any]], None]


Where = tuple[str | None, str | None]
"""The executions log and the directory the workers write records to (None: remote)."""


def _run_serial(todo: Sequence[Case], settings: CampaignSettings, where: Where,
                runner: Runner | None, done: Done) -> None:
    for case in todo:
        done(execute(case.key, case.spec, where[0], runner, where[1]))


def _run_pool(todo: Sequence[Case], settings: CampaignSettings, where: Where,
              runner: Runner | None, done: Done) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: fresh interpreters (no fork of a driver holding threads, e.g. tqdm's monitor)
    pool = ProcessPoolExecutor(max_workers=min(settings.workers, len(todo)),
                               mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = [pool.submit(execute, c.key, c.spec, where[0], runner, where[1])
                   for c in todo]
        for fut in as_completed(futures):
            done(fut.result())
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def local_cluster(workers: int) -> Any:
    """A Dask LocalCluster on loopback only: scheduler, workers, nannies and dashboards."""
    from distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        host="127.0.0.1", dashboard_address="127.0.0.1:0",
                        worker_dashboard_address=None, silence_logs=logging.ERROR)


def _run_dask(todo: Sequence[Case], settings: CampaignSettings, where: Where,
              runner: Runner | None, done: Done) -> None:
    from distributed import Client, as_completed

    cluster = local_cluster(settings.workers) if settings.scheduler == "local" else None
    client = Client(cluster if cluster is not None else settings.scheduler)
    futures: list[Any] = []
    try:
        futures = client.map(execute, [c.key for c in todo], [c.spec for c in todo],
                             log_path=where[0], runner=runner, out_dir=where[1], pure=False,
                             key=[f"case-{c.key}" for c in todo])
        for fut in as_completed(futures):
            done(fut.result())
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


_DISPATCH: dict[str, Callable[..., None]] = {"serial": _run_serial, "process": _run_pool,
                                             "dask": _run_dask}


# --------------------------------------------------------------------------- user grids

GRID_KEYS = ("name", "params", "architecture", "strategy", "delta", "mode", "grid",
             "battery_moves_aircraft", "admm", "oracle")


#: Default cap on a grid's cases (``hybrid-em campaign --max-cases``).
MAX_CASES = 10_000
#: Above this many cases, the campaign warns of its size before it starts.
WARN_CASES = 1_000


def _as_list(key: str, value: Any) -> list[Any]:
    values = value if isinstance(value, list) else [value]
    if not values:
        raise CampaignError(f"{key}: needs at least one value")
    return values


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_value(key: str, value: Any, base: Any) -> None:
    """A grid value of the type of the scenario's value at ``key`` (``base``; None: any
    scalar), numbers finite; CampaignError naming the key otherwise."""
    if isinstance(value, (list, dict)) or value is None:
        raise CampaignError(f"{key}: {value!r} must be a single value (a number, a string or "
                            "true/false)")
    if _is_number(value) and not math.isfinite(value):
        raise CampaignError(f"{key}: {value!r} must be a finite number")
    if base is None:
        return
    if _is_number(base) and not _is_number(value):
        raise CampaignError(f"{key}: {value!r} must be a number (the scenario's value is "
                            f"{base!r})")
    if isinstance(base, bool) and not isinstance(value, bool):
        raise CampaignError(f"{key}: {value!r} must be true or false")
    if isinstance(base, str) and not isinstance(value, str):
        raise CampaignError(f"{key}: {value!r} must be a string (the scenario's value is "
                            f"{base!r})")


def _base_value(base: Mapping[str, Any] | None, key: str) -> Any:
    """The scenario's value at a dotted key (None where it has none, or is not known)."""
    node: Any = base
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _scenario_values(params: Any) -> Mapping[str, Any] | None:
    """The grid's base scenario as a mapping (None when it cannot be loaded: the cases then
    fail with the loader's own error)."""
    import dataclasses

    from ..params import load_scenario

    try:
        return dataclasses.asdict(load_scenario(str(params)))
    except (ValueError, OSError):
        return None


def grid_cases(doc: Mapping[str, Any], max_cases: int = MAX_CASES) -> list[Case]:
    """The cases of a user grid: the product of ``grid`` (dotted key -> values) with the
    listed ``architecture``, ``strategy``, ``delta`` and ``mode`` values.

    Example::

        name: battery-and-resistance
        params: paper
        architecture: [parallel, series]
        strategy: admm
        delta: 60
        grid:
          battery.mass_kg: [1000, 2000, 3000]
          battery.resistance_ohm: [0.02, 0.035]

    Every value is checked before a case is made: of the scenario's type at its key, numbers
    finite, ``delta`` a number > 0; a grid of more than ``max_cases`` cases is refused
    (CampaignError naming the key, or the count).
    """
    from .cases import CaseError, check_spec

    if not isinstance(doc, Mapping):
        raise CampaignError("grid file: must hold a mapping (see hybrid-em campaign --help)")
    unknown = sorted(set(doc) - set(GRID_KEYS))
    if unknown:
        raise CampaignError(f"{unknown[0]}: unknown grid key (allowed: {', '.join(GRID_KEYS)})")
    grid = doc.get("grid") or {}
    if not isinstance(grid, Mapping):
        raise CampaignError("grid: must map dotted parameter keys to lists of values")
    axes: list[tuple[str, list[Any]]] = [
        ("architecture", _as_list("architecture", doc.get("architecture", "parallel"))),
        ("strategy", _as_list("strategy", doc.get("strategy", "admm"))),
        ("delta", _as_list("delta", doc.get("delta", 60.0))),
        ("mode", _as_list("mode", doc.get("mode", "open_loop")))]
    axes += [(f"set:{k}", _as_list(f"grid.{k}", v)) for k, v in grid.items()]
    base = _scenario_values(doc.get("params", "paper")) if grid else None
    for name, values in axes:
        key = f"grid.{name[4:]}" if name.startswith("set:") else name
        for value in values:
            _check_value(key, value, _base_value(base, name[4:]) if name.startswith("set:")
                         else None)
            if name == "delta" and not (_is_number(value) and value > 0):
                raise CampaignError(f"delta: {value!r} must be a number of seconds > 0")
    n_cases = math.prod(len(values) for _, values in axes)
    if n_cases > max_cases:
        raise CampaignError(f"grid: {n_cases} cases, more than the cap of {max_cases} "
                            "(--max-cases)")
    cases = []
    for combo in itertools.product(*(vals for _, vals in axes)):
        spec: dict[str, Any] = {"params": doc.get("params", "paper"), "set": {}, "label": {}}
        for (name, _), value in zip(axes, combo, strict=True):
            if name.startswith("set:"):
                spec["set"][name[4:]] = value
                spec["label"][name[4:]] = value
            else:
                spec[name] = value
        for opt in ("battery_moves_aircraft", "admm", "oracle"):
            if opt in doc:
                spec[opt] = doc[opt]
        try:
            check_spec(spec)
        except CaseError as exc:
            raise CampaignError(str(exc)) from None
        slug = "_".join(str(v) for v in combo)
        cases.append(make_case(spec, slug))
    return cases


def load_grid(path: str | Path, max_cases: int = MAX_CASES) -> tuple[str, list[Case]]:
    """A grid file's name (default: the file's stem; a single folder name) and cases."""
    from ..params import load_yaml

    doc = load_yaml(path)
    name = str(doc.get("name", Path(path).stem)) if isinstance(doc, Mapping) else "grid"
    try:
        check_folder_name("name", name)
    except ValueError as exc:
        raise CampaignError(str(exc)) from None
    return name, grid_cases(doc, max_cases)


TABLE_FIELDS = ("status", "outcome", "solver_status", "fuel_kg", "final_energy_mj", "final_soc",
                "iterations", "solve_time_s", "initial_mass_kg", "battery_mass_kg", "error")


def grid_table(cases: Iterable[Case], report: CampaignReport) -> list[dict[str, Any]]:
    """One row per case: its axes, then the outcome's figures (empty where it failed)."""
    rows = []
    for case in cases:
        rec = report.records.get(case.key, {})
        res = rec.get("result") or {}
        row: dict[str, Any] = {"key": case.key}
        for name in ("architecture", "strategy", "delta", "mode"):
            row[name] = case.spec.get(name)
        row.update(case.spec.get("label", {}))
        for name in TABLE_FIELDS:
            row[name] = rec.get("error") if name == "error" else (
                rec.get("status", "missing") if name == "status" else res.get(name))
        rows.append(row)
    return rows
