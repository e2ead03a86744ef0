"""The core's YAML files as package data, and a non-editable install that runs from anywhere.

The files live in ``src/hybrid_em/config`` (listed in pyproject's package data), the ROS nodes'
parameter files in their packages' ``config/`` (installed to ``share/<package>/config``), and
the repository's ``config/`` holds relative links to both.
The slow test builds a wheel of a copy of the sources, installs it into a throw-away
environment that sees neither the checkout's ``src/`` nor its config/, and reproduces Table II
there with ``python -m hybrid_em.cli table2``: the same figures as the checkout gives.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
from importlib.util import find_spec
from pathlib import Path

import pytest

from hybrid_em import params
from hybrid_em.params import PARAMETER_SETS, config_dir, load_scenario, packaged_config_dir

ROOT = Path(__file__).resolve().parents[1]
PACKAGED = ROOT / "src" / "hybrid_em" / "config"
CORE_YAMLS = {"params_paper.yaml", "params_authors_code.yaml", "flight_plan.yaml", "solver.yaml"}
#: config/<link> -> the ROS package's own file.
ROS_NODE_YAMLS = {"energy_manager.yaml": "hybrid_em_node/config/energy_manager.yaml",
                  "flight_plan_node.yaml": "hybrid_em_node/config/flight_plan.yaml",
                  "plant_sim.yaml": "plant_sim/config/plant_sim.yaml"}
TABLE2_KEYS = ("parallel", "series", "parallel_savings_percent", "series_savings_percent")


# ---------------------------------------------------------------------------- the layout


def test_core_yamls_are_package_data_and_config_links_to_them() -> None:
    assert {p.name for p in PACKAGED.glob("*.yaml")} == CORE_YAMLS
    assert set(PARAMETER_SETS.values()) <= CORE_YAMLS
    for name in CORE_YAMLS:
        link = ROOT / "config" / name
        assert link.is_symlink() and not Path(os.readlink(link)).is_absolute(), link
        assert link.resolve() == (PACKAGED / name).resolve(), link
    for name, target in ROS_NODE_YAMLS.items():  # the ROS parameter files: their packages'
        link = ROOT / "config" / name
        assert link.is_symlink() and not Path(os.readlink(link)).is_absolute(), link
        assert link.resolve() == (ROOT / target).resolve(), link


def test_ros_packages_install_their_config_files() -> None:
    """Each ament_python package with a config/ lists it under share/<package>/config."""
    for target in ROS_NODE_YAMLS.values():
        package = target.split("/")[0]
        setup_py = (ROOT / package / "setup.py").read_text(encoding="utf-8")
        assert '(f"share/{PACKAGE}/config", glob("config/*' in setup_py, package
    setup_py = (ROOT / "hybrid_em_flight" / "setup.py").read_text(encoding="utf-8")
    assert '(f"share/{PACKAGE}/config", glob("config/*"))' in setup_py
    assert (ROOT / "hybrid_em_flight" / "config" / "fastdds_loopback.xml").is_file()
    link = ROOT / "tools" / "dds" / "fastdds_loopback.xml"  # what tools/ros_env.sh exports
    assert link.resolve() == (ROOT / "hybrid_em_flight/config/fastdds_loopback.xml").resolve()


def test_installed_packages_find_their_config_through_the_ament_index() -> None:
    """After `make build`: share/<package>/config holds the files the launcher passes."""
    ament = pytest.importorskip("ament_index_python.packages")
    for target in ROS_NODE_YAMLS.values():
        package, _, rel = target.partition("/")
        try:
            share = Path(ament.get_package_share_directory(package))
        except ament.PackageNotFoundError:
            pytest.skip(f"{package} is not built")
        assert (share / rel).is_file(), share / rel


def test_package_data_globs_cover_the_config_directory() -> None:
    tomllib = pytest.importorskip("tomllib")
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    globs = doc["tool"]["setuptools"]["package-data"]["hybrid_em"]
    base = ROOT / "src" / "hybrid_em"
    shipped = {p for g in globs for p in base.glob(g)}
    assert {PACKAGED / name for name in CORE_YAMLS} <= shipped


def test_config_dir_in_the_checkout(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("HYBRID_EM_CONFIG_DIR", raising=False)
    assert packaged_config_dir().resolve() == PACKAGED.resolve()
    # The checkout's config/: the core's files and the ROS nodes' side by side.
    assert config_dir().resolve() == (ROOT / "config").resolve()
    assert load_scenario("paper").name == "paper"
    monkeypatch.setenv("HYBRID_EM_CONFIG_DIR", str(tmp_path))
    assert config_dir() == tmp_path


def test_a_config_dir_that_does_not_link_to_the_package_is_not_used(tmp_path: Path) -> None:
    """The checkout's config/ is taken only when its files are this package's own."""
    packaged = tmp_path / "src" / "hybrid_em" / "config"
    packaged.mkdir(parents=True)
    (tmp_path / "config").mkdir()
    probe = PARAMETER_SETS["paper"]
    shutil.copy2(PACKAGED / probe, packaged / probe)
    assert params._checkout_config_dir(packaged) is None  # no config/<probe> at all
    shutil.copy2(PACKAGED / probe, tmp_path / "config" / probe)
    assert params._checkout_config_dir(packaged) is None  # a copy, not a link
    (tmp_path / "config" / probe).unlink()
    (tmp_path / "config" / probe).symlink_to(Path("..", "src", "hybrid_em", "config", probe))
    assert params._checkout_config_dir(packaged) == tmp_path / "config"


# ---------------------------------------------------------------------------- a wheel install


def _can_build_wheels_offline() -> bool:
    """setuptools >= 70.1 has bdist_wheel itself; older ones need the wheel package."""
    import setuptools

    major, minor = (int(x) for x in setuptools.__version__.split(".")[:2])
    return (major, minor) >= (70, 1) or find_spec("wheel") is not None


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(python, site-packages) of a throw-away environment holding a wheel install of the
    core; its other dependencies come from this interpreter's site-packages."""
    tmp = tmp_path_factory.mktemp("wheel")
    # Build from a copy: setuptools writes build/ into the project, which here is colcon's.
    source = tmp / "source"
    source.mkdir()
    shutil.copy2(ROOT / "pyproject.toml", source)
    shutil.copytree(ROOT / "src", source / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    env_dir = tmp / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True,
                   capture_output=True, timeout=120)
    python = env_dir / "bin" / "python"
    purelib = Path(subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True, timeout=60).stdout.strip())
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-compile",
           "--disable-pip-version-check", "--target", str(purelib), str(source)]
    if _can_build_wheels_offline():
        # Otherwise pip fetches the build backend from the configured index, as `make venv`
        # does for the editable install.
        cmd.insert(4, "--no-build-isolation")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # numpy & co. from this interpreter, by a .pth listing its site directories. Lines in a
    # .pth only extend sys.path: the .pth files in those directories (among them the editable
    # install's, which adds the checkout's src/) are not run.
    deps = [*site.getsitepackages(), sysconfig.get_paths()["purelib"]]
    (purelib / "zz_test_dependencies.pth").write_text(
        "".join(f"{d}\n" for d in dict.fromkeys(deps)), encoding="utf-8")
    return python, purelib


def _outside_env() -> dict[str, str]:
    """This environment without anything that points at the checkout."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "HYBRID_EM_CONFIG_DIR", "VIRTUAL_ENV")}
    env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = "1"
    return env


@pytest.mark.slow
def test_wheel_install_is_used_and_holds_the_yamls(wheel_env: tuple[Path, Path],
                                                   tmp_path: Path) -> None:
    python, purelib = wheel_env
    assert {p.name for p in (purelib / "hybrid_em" / "config").glob("*.yaml")} == CORE_YAMLS
    probe = (
        "import json, sys, importlib.metadata as md\n"
        "import hybrid_em, numpy\n"
        "from hybrid_em.params import config_dir, load_scenario, packaged_config_dir\n"
        "(script,) = md.entry_points(group='console_scripts', name='hybrid-em')\n"
        "print(json.dumps({'file': hybrid_em.__file__, 'config': str(config_dir()),\n"
        "    'packaged': str(packaged_config_dir()), 'path': sys.path,\n"
        "    'scenario': load_scenario('authors-code').name, 'script': script.value}))\n"
    )
    proc = subprocess.run([str(python), "-c", probe], cwd=tmp_path, env=_outside_env(),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert Path(got["file"]).is_relative_to(purelib), got["file"]
    assert Path(got["config"]) == Path(got["packaged"]) == purelib / "hybrid_em" / "config"
    src = (ROOT / "src").resolve()
    assert not [p for p in got["path"] if p and Path(p).resolve().is_relative_to(src)]
    assert got["scenario"] == "authors-code"
    assert got["script"] == "hybrid_em.cli:main"


@pytest.mark.slow
def test_wheel_install_reproduces_table2(wheel_env: tuple[Path, Path], tmp_path: Path) -> None:
    from hybrid_em.studies.table2 import reproduce_table2

    python, _ = wheel_env
    out = tmp_path / "table2.json"
    proc = subprocess.run(
        [str(python), "-m", "hybrid_em.cli", "table2", "--params", "paper", "--json", str(out)],
        cwd=tmp_path, env=_outside_env(), capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Table II reproduction, parameter set 'paper'" in proc.stdout
    installed = json.loads(out.read_text(encoding="utf-8"))
    checkout = reproduce_table2("paper")
    for key in TABLE2_KEYS:
        assert installed[key].keys() == checkout[key].keys(), key
        for case, fuel in checkout[key].items():
            assert installed[key][case] == pytest.approx(fuel, rel=1e-9), f"{key}.{case}"
    assert installed["conventional"] == pytest.approx(checkout["conventional"], rel=1e-9)
    assert installed["orderings_hold"] == checkout["orderings_hold"]
    for arch in ("parallel", "series"):
        assert 0.0 < installed[arch]["variable_mass"] < installed[arch]["cdcs"]
