"""Argument parsing shared by the executables (lat_sim.cli.arguments): CFP and
DCFP from comma-separated numbers, validated; errors as one stderr line."""

from __future__ import annotations

import argparse

import pytest
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.cli.arguments import (
    OneLineArgumentParser,
    cfp_argument,
    dcfp_argument,
    fail,
    warn,
)


def test_cfp_and_dcfp_from_text() -> None:
    assert cfp_argument("1, 2,3,4,5 ,0.9") == CostFunctionParameters(1, 2, 3, 4, 5, 0.9)
    assert dcfp_argument("1,2,3,4,5") == DesiredCostFunctionParameters(1, 2, 3, 4, 5)


@pytest.mark.parametrize(
    ("parse", "text", "message"),
    [
        (cfp_argument, "1,2,3", "--cfp needs 6 comma-separated numbers .*, got 3: '1,2,3'"),
        (cfp_argument, "1,2,3,4,5,x", "--cfp: not a number in '1,2,3,4,5,x'"),
        (cfp_argument, "1,2,3,4,5,0", r"--cfp: decay must be in \(0, 1\], got 0.0"),
        (dcfp_argument, "1,2,3,4,5,6", "--dcfp needs 5 comma-separated numbers"),
        (dcfp_argument, "1,2,3,-4,5", "--dcfp: DCFP w_curvature_rate must be finite and > 0"),
        (dcfp_argument, "0,2,3,4,5", "--dcfp: DCFP w_lateral_offset must be finite and > 0"),
    ],
)
def test_bad_text_names_the_option_and_the_problem(parse, text: str, message: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        parse(text)


def test_parser_errors_are_one_line_with_exit_2(capsys: pytest.CaptureFixture) -> None:
    parser = OneLineArgumentParser(prog="lat_sim x")
    parser.add_argument("--cfp", type=cfp_argument, required=True)
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["--cfp", "1,2"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert (
        err.startswith("lat_sim x: error: argument --cfp: --cfp needs 6") and "(see --help)" in err
    )


def test_fail_joins_the_message_onto_one_line(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as info:
        fail("lat_sim y", "first\n  second", 3)
    assert info.value.code == 3
    assert capsys.readouterr().err == "lat_sim y: error: first second\n"


def test_a_value_that_starts_with_a_dash_is_told_how_to_pass_it(
    capsys: pytest.CaptureFixture,
) -> None:

    parser = OneLineArgumentParser(prog="p")
    parser.add_argument("--dcfp")
    with pytest.raises(SystemExit) as exit_info:
        parser.parse_args(["--dcfp", "-1,1,1,1,1"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "goes as --option=VALUE" in err and err.count("\n") == 1
    assert parser.parse_args(["--dcfp=-1,1,1,1,1"]).dcfp == "-1,1,1,1,1"


def test_a_warning_is_one_line_and_the_run_goes_on(capsys: pytest.CaptureFixture) -> None:
    warn("lat_sim prepare", "bag b is truncated:\n  read 1.0 s")
    assert capsys.readouterr().err == "lat_sim prepare: warning: bag b is truncated: read 1.0 s\n"
