"""The paper's neutral weights (lat_tuner.neutral) and ``lat_tuner neutral``."""

import json
from pathlib import Path

import numpy as np
import pytest
from lat_planner.weights import WEIGHT_NAMES
from lat_sim.closed_loop.simulation import simulate_section
from lat_tuner.cli import neutral as neutral_cli
from lat_tuner.neutral import (
    PROBE_SETS,
    closed_loop,
    deviations,
    load_all_sections,
    neutral_weights,
    probe_cfps,
)
from lat_tuner.paper_sets import paper_dcfp


def test_the_closed_loop_is_the_reference_loop(small_data: tuple) -> None:
    """The structured planner's closed loop equals the OSQP reference loop."""
    section = small_data[0][0]
    cfp = paper_dcfp("C").as_planner_parameters(decay=0.97)
    fast, reference = closed_loop(section, cfp), simulate_section(section, cfp)
    np.testing.assert_allclose(fast.states, reference.states, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(fast.inputs, reference.inputs, rtol=1e-7, atol=1e-12)


def test_the_probes_are_the_papers_sets_with_unit_decay() -> None:
    assert PROBE_SETS == tuple("ABCDEFGHIJ")
    probes = probe_cfps()
    assert len(probes) == 10 and {p.decay for p in probes} == {1.0}
    assert probes[2].as_tuple()[:5] == paper_dcfp("C").as_tuple()


def test_neutral_weights_are_inverse_variances_of_the_pooled_errors(small_data: tuple) -> None:
    sections = small_data[0][:2]
    errors, inputs = [], []
    for name in ("A", "F"):
        cfp = paper_dcfp(name).as_planner_parameters()
        for section in sections:
            run = simulate_section(section, cfp)
            errors.append(run.states - run.desired)
            inputs.append(run.inputs)
    expected = 1.0 / np.append(np.var(np.vstack(errors), axis=0), np.var(np.concatenate(inputs)))
    np.testing.assert_allclose(neutral_weights(sections, ("A", "F")), expected, rtol=1e-6)


def test_deviations_are_the_mean_and_max_absolute_errors(small_data: tuple) -> None:
    section = small_data[1][0]
    cfp = paper_dcfp("B").as_planner_parameters()
    run = closed_loop(section, cfp)
    error = np.abs(run.states - run.desired)
    result = deviations([section], cfp)
    np.testing.assert_allclose(result.mean_abs, error.mean(axis=0))
    np.testing.assert_allclose(result.max_abs, error.max(axis=0))
    assert result.rows == section.steps


def test_all_sections_are_loaded_unsplit(prepared: Path, small_data: tuple) -> None:
    names = sorted(s.name for s in load_all_sections([prepared]))
    assert names == sorted(s.name for group in small_data for s in group)
    train_only = load_all_sections([prepared / "train"])
    assert len(train_only) == len(small_data[0])


def test_cli_prints_the_table_beside_table_1(
    prepared: Path, small_data: tuple, capsys: pytest.CaptureFixture
) -> None:
    assert neutral_cli.main(["--data", str(prepared), "--probes", "A,B"]) == 0
    out = capsys.readouterr().out
    expected = neutral_weights(load_all_sections([prepared]), ("A", "B"))
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines()[2:]}
    assert list(rows) == list(WEIGHT_NAMES)
    mean = neutral_cli.table_1_geometric_mean()
    for name, weight, gm in zip(WEIGHT_NAMES, expected, mean, strict=True):
        assert float(rows[name][0]) == pytest.approx(weight, rel=1e-3)
        assert float(rows[name][1]) == pytest.approx(gm, rel=1e-3)
    assert "probe planners A,B with beta = 1" in out


def test_cli_json_is_one_object_of_the_five_weights(
    prepared: Path, capsys: pytest.CaptureFixture
) -> None:
    assert neutral_cli.main(["--data", str(prepared), "--json", "--probes", "A"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert list(printed) == ["neutral_cfp"]
    assert list(printed["neutral_cfp"]) == [
        "w_lateral_offset",
        "w_heading",
        "w_curvature",
        "w_curvature_rate",
        "w_curvature_accel",
    ]
    expected = neutral_weights(load_all_sections([prepared]), ("A",))
    np.testing.assert_allclose(list(printed["neutral_cfp"].values()), expected, rtol=1e-12)


def test_cli_probes_default_to_all_ten_sets(
    prepared: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = []

    def spy(sections: list, probes: tuple = PROBE_SETS) -> np.ndarray:
        seen.append(list(probes))
        return np.ones(5)

    monkeypatch.setattr(neutral_cli, "neutral_weights", spy)
    assert neutral_cli.main(["--data", str(prepared), "--json"]) == 0
    assert neutral_cli.main(["--data", str(prepared), "--json", "--probes", "c-e,J"]) == 0
    assert seen == [list("ABCDEFGHIJ"), ["C", "D", "E", "J"]]


def test_cli_table_1_geometric_mean() -> None:
    gm = neutral_cli.table_1_geometric_mean()
    np.testing.assert_allclose(gm, [15.86, 7921, 1.090e6, 1.990e5, 2.124e4], rtol=1e-3)


@pytest.mark.parametrize(
    ("argv", "status", "message"),
    [
        (["--probes", "K"], 2, "--probes: 'K' is not one of the paper's sets A-J"),
        ([], 2, "the following arguments are required: --data"),
    ],
)
def test_cli_bad_arguments_are_one_line(
    argv: list[str], status: int, message: str, capsys: pytest.CaptureFixture
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        neutral_cli.main(argv if not argv or argv[0] != "--probes" else ["--data", "x", *argv])
    assert exit_info.value.code == status
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_cli_missing_data_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_info:
        neutral_cli.main(["--data", str(tmp_path / "none")])
    assert exit_info.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("lat_tuner neutral: error: ") and "no such file" in err
    assert err.count("\n") == 1
