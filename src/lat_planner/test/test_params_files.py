"""lat_planner.params_files: which sections of a params file apply to a node."""

from __future__ import annotations

from pathlib import Path

import pytest
from lat_planner.errors import ParameterError
from lat_planner.params_files import (
    check_params_files,
    files_defining,
    key_matches,
    params_files,
)


@pytest.mark.parametrize(
    ("key", "name", "applies"),
    [
        ("/**", "/lat_planner", True),
        ("/**", "/car1/lat_planner", True),
        ("/**/lat_planner", "/car1/sub/lat_planner", True),
        ("/**/lat_planner", "/lat_planner", True),
        ("/**/lat_planer", "/lat_planner", False),
        ("lat_planner", "/lat_planner", True),
        ("/car1/lat_planner", "/car1/lat_planner", True),
        ("/car1/lat_planner", "/car2/lat_planner", False),
        ("/*/lat_planner", "/car1/lat_planner", True),
        ("/*/lat_planner", "/lat_planner", False),
        ("/car*/lat_planner", "/car7/lat_planner", True),
    ],
)
def test_keys_match_as_rcl_matches_them(key: str, name: str, applies: bool) -> None:
    assert key_matches(key, name) is applies


def test_files_are_found_in_a_command_line() -> None:
    argv = ["planner", "--ros-args", "--params-file", "a.yaml", "-p", "x:=1", "--params-file", "b"]
    assert params_files(argv) == [Path("a.yaml"), Path("b")]


def test_a_file_with_no_section_for_the_node_is_refused_naming_it(tmp_path: Path) -> None:
    typo = tmp_path / "typo.yaml"
    typo.write_text("/**/lat_planer:\n  ros__parameters:\n    w_heading: 5.0\n")
    good = tmp_path / "good.yaml"
    good.write_text("/**:\n  ros__parameters:\n    w_heading: 5.0\n")
    check_params_files([good], "/lat_planner")
    with pytest.raises(ParameterError, match=r"typo\.yaml has no section for this node "):
        check_params_files([good, typo], "/lat_planner")
    with pytest.raises(ParameterError, match=r"its keys: /\*\*/lat_planer"):
        check_params_files([typo], "/lat_planner")


def test_the_file_setting_a_parameter_is_named(tmp_path: Path) -> None:
    first = tmp_path / "first.yaml"
    first.write_text("/**:\n  ros__parameters:\n    w_heding: 5.0\n")
    second = tmp_path / "second.yaml"
    second.write_text("lat_planner:\n  ros__parameters:\n    w_heding: 6.0\n    decy: 1.0\n")
    assert files_defining([first, second], ["w_heding", "decy", "other"]) == {
        "w_heding": first,
        "decy": second,
    }
