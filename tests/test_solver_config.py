"""config/solver.yaml: the defaults, and bad values rejected with the key named."""

from __future__ import annotations

from pathlib import Path

import pytest

from hybrid_em.mpc import MpcSettings, load_mpc_settings
from hybrid_em.params import ConfigError, config_dir


def test_solver_yaml_holds_the_defaults() -> None:
    assert load_mpc_settings(config_dir() / "solver.yaml") == MpcSettings()


@pytest.mark.parametrize("text, key", [
    ("admm:\n  max_iterations: 0\n", "admm.max_iterations"),
    ("admm:\n  eps_rel: fast\n", "mpc.admm.eps_rel"),
    ("admm:\n  penalty_weights: [1, 2]\n", "mpc.admm.penalty_weights"),
    ("solver: simplex\n", "mpc.solver"),
    ("warm_start: 3\n", "mpc.warm_start"),
    ("colour: blue\n", "mpc.colour"),
])
def test_bad_solver_settings_name_the_key(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "solver.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_mpc_settings(path)


def test_overrides_replace_single_keys(tmp_path: Path) -> None:
    path = config_dir() / "solver.yaml"
    settings = load_mpc_settings(path, {"solver": "oracle", "admm.max_iterations": 77})
    default = MpcSettings()
    assert settings.solver == "oracle" and settings.admm.max_iterations == 77
    # Every other key, the ADMM's included, keeps the file's value.
    assert settings.admm.eps_rel == default.admm.eps_rel
    assert settings.fallback_solver == default.fallback_solver
    with pytest.raises(ConfigError, match=r"admm\.max_iterations=0: must be >= 1"):
        load_mpc_settings(path, {"admm.max_iterations": 0})
    empty = tmp_path / "empty.yaml"
    empty.write_text("", encoding="utf-8")
    assert load_mpc_settings(empty, {"admm.eps_rel": 1e-4}).admm.eps_rel == 1e-4
