"""What the nodes' main() reads of their start-up arguments, without ROS: the params files'
sections and the parameter names given (the names a node must have declared)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hybrid_em_ros.parameters import given_parameters, params_file_sections, params_files


def test_sections_and_given_names(tmp_path: Path) -> None:
    mine = tmp_path / "mine.yaml"
    mine.write_text("energy_manager:\n  ros__parameters:\n    solver: admm\n"
                    "    admm: {eps_rel: 1.0e-6}\n"
                    "recorder:\n  ros__parameters:\n    bag_path: x\n"
                    "/**:\n  ros__parameters:\n    use_sim_time: true\n", encoding="utf-8")
    argv = ["exe", "--ros-args", "--params-file", str(mine), "-p", "max_iterations:=5",
            "--param", "recorder:bag_path:=y", "-p", "energy_manager:warm_start:=false",
            "-r", "__ns:=/ac1"]
    assert params_files(argv) == [str(mine)]
    sections = {str(mine): params_file_sections(str(mine))}
    assert set(sections[str(mine)]) == {"energy_manager", "recorder", "/**"}
    given = given_parameters(argv, "energy_manager", "/ac1/energy_manager", sections)
    # Its own section (nested keys dotted), the wildcard's, -p for all and -p for it alone.
    assert given == {"solver", "admm.eps_rel", "use_sim_time", "max_iterations", "warm_start"}
    by_full_name = {str(mine): {"/ac1/energy_manager": {"solver": "admm"}}}
    assert given_parameters([], "energy_manager", "/ac1/energy_manager", by_full_name) == \
        {"solver"}


@pytest.mark.parametrize(("text", "says"), [
    (None, "no such file"),
    ("", "empty"),
    ("energy_manager: {ros__parameters: [\n", "not a readable YAML file"),
    ("energy_manager: 3\n", "must map node names"),
])
def test_bad_params_files_name_the_file_and_rule(tmp_path: Path, text: str | None,
                                                 says: str) -> None:
    path = tmp_path / "p.yaml"
    if text is not None:
        path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=says) as exc:
        params_file_sections(str(path))
    assert str(path) in str(exc.value)
    with pytest.raises(ValueError, match="a directory"):
        params_file_sections(str(tmp_path))
