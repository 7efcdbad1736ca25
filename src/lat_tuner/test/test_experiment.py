import json
from pathlib import Path

import numpy as np
import pytest
from lat_tuner.cli import experiment as experiment_cli
from lat_tuner.experiment import generate_dcfps, neutral_weights


def test_generated_sets_are_neutral_weights_times_bounded_factors(small_data: tuple) -> None:
    train, _ = small_data
    neutral = neutral_weights(train)
    assert np.all(np.isfinite(neutral)) and np.all(neutral > 0)
    sets = generate_dcfps(train, 4, seed=9)
    assert [name for name, _ in sets] == ["G1", "G2", "G3", "G4"]
    for _, dcfp in sets:
        factors = np.array(dcfp.as_tuple()) / neutral
        assert np.all((factors >= 0.25) & (factors <= 4.0))
    again = generate_dcfps(train, 4, seed=9)
    assert [d for _, d in again] == [d for _, d in sets]


def test_experiment_cli_tables_the_paper_sets(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "exp"
    args = [
        "--data",
        str(prepared),
        "--sets",
        "A,C",
        "--seed",
        "1",
        "--out",
        str(out),
        "--maxiter",
        "3",
        "--popsize",
        "3",
    ]
    assert experiment_cli.main(args) == 0
    printed = capsys.readouterr().out
    assert "| A |" in printed and "| C |" in printed
    assert "-9.18 %" in printed and "-15.32 %" in printed  # the paper's changes beside ours
    summary = json.loads((out / "experiment.json").read_text())
    assert [s["set"] for s in summary["sets"]] == ["A", "C"]
    for record in summary["sets"]:
        assert record["test_cost_dcfp_planner"] > 0
    assert (out / "experiment.md").is_file()


def test_experiment_cli_rejects_unknown_sets(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    with pytest.raises(SystemExit) as info:
        experiment_cli.main(["--data", str(prepared), "--sets", "A-Q", "--out", str(tmp_path)])
    assert info.value.code == 2
    assert "not a range of the sets A-J" in capsys.readouterr().err
