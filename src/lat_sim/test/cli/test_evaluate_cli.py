"""``lat_sim evaluate`` (lat_sim.cli.evaluate): the JSON of design section 7,
equal to the library's evaluation; bad arguments and bad files in one line."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.cli import evaluate as evaluate_cli
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.closed_loop.section import load_sections, save_section
from lat_sim.data.synthetic import random_sections

DCFP = "14.9,3.38e4,1.61e6,2.34e5,8.46e3"
CFP = DCFP + ",0.98"


@pytest.fixture(scope="module")
def prepared(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("prepared")
    for section in random_sections(3, 2, duration_s=(6.0, 8.0), u_bound=3e-3):
        save_section(section, folder / f"{section.name}.npz")
    return folder


def test_json_output_matches_the_library(prepared: Path, capsys: pytest.CaptureFixture) -> None:
    assert (
        evaluate_cli.main(["--prepared", str(prepared), "--cfp", CFP, "--dcfp", DCFP, "--json"])
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    sections = load_sections(prepared)
    dcfp = DesiredCostFunctionParameters.from_sequence([float(x) for x in DCFP.split(",")])
    expected = evaluate(sections, dcfp.as_planner_parameters(0.98), dcfp)
    assert printed == json.loads(json.dumps(expected.as_json()))
    assert set(printed) == {"total_cost", "sections"}
    assert [s["name"] for s in printed["sections"]] == [s.name for s in sections]
    assert [s["steps"] for s in printed["sections"]] == [s.steps for s in sections]
    assert printed["total_cost"] == pytest.approx(sum(s["cost"] for s in printed["sections"]))
    assert printed["total_cost"] > 0


def test_a_single_file_evaluates_its_section(prepared: Path, capsys: pytest.CaptureFixture) -> None:
    one = sorted(prepared.glob("*.npz"))[0]
    args = ["--prepared", str(one), "--cfp", CFP, "--dcfp", DCFP, "--json"]
    assert evaluate_cli.main(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert [s["name"] for s in printed["sections"]] == [one.stem]


def test_repeated_evaluation_is_identical(prepared: Path, capsys: pytest.CaptureFixture) -> None:
    args = ["--prepared", str(prepared), "--cfp", CFP, "--dcfp", DCFP, "--json"]
    evaluate_cli.main(args)
    first = capsys.readouterr().out
    evaluate_cli.main(args)
    assert capsys.readouterr().out == first


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--cfp", "1,2,3"], "--cfp needs 6 comma-separated numbers"),
        (["--cfp", "1,2,3,4,5,2"], r"--cfp: decay must be in \(0, 1\]"),
        (["--cfp", "1,2,x,4,5,1"], "--cfp: not a number"),
        (["--dcfp", "1,2,3,4,-5"], "--dcfp: DCFP w_curvature_accel must be finite and > 0"),
        (["--evaluator", "magic"], "invalid choice: 'magic'"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(
    prepared: Path, capsys: pytest.CaptureFixture, args: list[str], message: str
) -> None:
    base = {"--prepared": str(prepared), "--cfp": CFP, "--dcfp": DCFP}
    for key, value in zip(args[::2], args[1::2], strict=True):
        base[key] = value
    argv = [x for kv in base.items() for x in kv]
    with pytest.raises(SystemExit) as info:
        evaluate_cli.main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert re.search(message, err), err


def test_bad_section_file_gives_one_line_and_exit_1(
    tmp_path: Path, prepared: Path, capsys: pytest.CaptureFixture
) -> None:
    section = load_sections(prepared)[0]
    arrays = section.arrays()
    arrays["v_sim"][4] = np.nan
    np.savez(tmp_path / "broken.npz", **arrays)
    with pytest.raises(SystemExit) as info:
        evaluate_cli.main(["--prepared", str(tmp_path), "--cfp", CFP, "--dcfp", DCFP])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "broken.npz: array 'v_sim' is not finite (NaN or inf) at index 4" in err


@pytest.mark.parametrize("evaluator", ["reference", "fast"])
def test_sections_of_different_horizons_are_one_line_naming_two(
    tmp_path: Path, capsys: pytest.CaptureFixture, evaluator: str
) -> None:
    a, b = random_sections(3, 2, duration_s=(6.0, 8.0))
    save_section(a, tmp_path / f"{a.name}.npz")
    save_section(b.with_horizon(20), tmp_path / f"{b.name}.npz")
    argv = ["--prepared", str(tmp_path), "--cfp", CFP, "--dcfp", DCFP, "--evaluator", evaluator]
    with pytest.raises(SystemExit) as info:
        evaluate_cli.main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 1 and err.count("\n") == 1 and "Traceback" not in err
    one, two = (tmp_path / f"{s.name}.npz" for s in (a, b))  # by file: names may repeat
    assert f"sections {one} and {two} differ in their horizon N (30 and 20)" in err
