"""Tests of lat_tuner.horizon_study: every cell on the same windows, a shorter horizon
equal to preparing with it, the cost per second, one cell tuned end to end, the heat
map written whole or not at all."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import BinaryIO, cast

import numpy as np
import pytest
from lat_planner.weights import CostFunctionParameters
from lat_sim.closed_loop.driving_dynamics import DrivingDynamics
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive
from lat_sim.data.prepare import PrepareOptions, prepare_drive
from lat_sim.output_files import OutputFolderError
from lat_tuner.errors import TunerError
from lat_tuner.horizon_study import (
    CellOutcome,
    cost_per_second,
    heat_map,
    prepare_study_data,
    run_cell,
    table_markdown,
)
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search import DESettings

OPTIONS = PrepareOptions(min_section_s=6.0, max_section_s=15.0)
TIMES = (0.1, 0.2)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("study_bags")
    return [
        write_raw_bag(folder / f"drive{seed}", synthetic_drive(seed, SyntheticDriveOptions(
            duration_s=28.0 + 4 * seed))[0])
        for seed in range(3)
    ]  # fmt: skip


@pytest.fixture(scope="module")
def data(bags: list[Path]):
    return prepare_study_data(bags, TIMES, 12, OPTIONS, seed=1, test_fraction=0.3)


def test_every_sample_time_has_the_same_windows_at_the_same_times(data) -> None:
    assert data.train and data.test and not set(data.train) & set(data.test)
    assert sorted(data.train + data.test) == sorted(w.name for w in data.windows)
    for window in data.windows:
        cut = [data.sections[ts][window.name] for ts in TIMES]
        for section, ts in zip(cut, TIMES, strict=True):
            assert section.ts == ts and section.horizon_steps == 12
            assert section.t[0] == pytest.approx(window.start_s, abs=1e-6)
            assert section.t[-1] == pytest.approx(window.stop_s, abs=1e-6)
            # Each cut section starts on the true centreline, as a prepared one does.
            np.testing.assert_array_equal(section.x0, [0.0, *section.ref_true[0]])
        # The coarse grid's rows are rows of the fine grid: same time, same speed.
        fine, coarse = cut
        np.testing.assert_allclose(fine.t[::2], coarse.t, atol=1e-9)
        np.testing.assert_allclose(fine.v_sim[::2], coarse.v_sim, rtol=1e-12)


def test_a_shorter_horizon_is_what_preparing_with_it_gives(bags: list[Path], data) -> None:
    window = data.windows[0]
    cut = data.sections[0.1][window.name].with_horizon(5)
    direct = prepare_drive(
        read_raw_bag(bags[int(window.bag[-1])]),
        window.bag,
        replace(OPTIONS, sample_time_s=0.1, horizon_steps=5),
    ).sections
    (section,) = [s for s in direct if s.t[0] <= cut.t[0] + 1e-9 and s.t[-1] >= cut.t[-1] - 1e-9]
    rows = np.flatnonzero(np.isin(np.round(section.t, 6), np.round(cut.t, 6)))
    assert rows.size == cut.steps
    np.testing.assert_array_equal(section.v_plan[rows], cut.v_plan)
    np.testing.assert_array_equal(section.ref_plan[rows], cut.ref_plan)
    np.testing.assert_array_equal(section.delta_d[rows], cut.delta_d)
    assert cut.geometry is not None
    np.testing.assert_array_equal(cut.geometry.v_plan_last, section.geometry.v_plan_last[rows])


def test_cost_per_second_is_the_stage_cost_integrated_over_time(data) -> None:
    dcfp = paper_dcfp("A")
    cfp = CostFunctionParameters(*dcfp.as_tuple(), 1.0)
    for ts in TIMES:
        sections = [data.sections[ts][name] for name in data.test]
        cost = evaluate(sections, cfp, dcfp, "fast").total_cost
        seconds = sum((s.steps - 1) * s.ts for s in sections)
        assert cost_per_second(cost, sections) == pytest.approx(cost * ts / seconds, rel=1e-15)
    # At half the Ts, J doubles about and J Ts / T stays about the same.
    per_s = [
        cost_per_second(
            evaluate([data.sections[ts][n] for n in data.test], cfp, dcfp, "fast").total_cost,
            [data.sections[ts][n] for n in data.test],
        )
        for ts in TIMES
    ]
    assert per_s[0] == pytest.approx(per_s[1], rel=0.5)


def test_one_cell_is_tuned_and_judged_on_its_windows(data, tmp_path: Path) -> None:
    settings = DESettings(seed=2, maxiter=2, popsize=2)
    cell = run_cell(data, 8, 0.2, paper_dcfp("A"), settings)
    assert (cell.horizon_steps, cell.sample_time_s) == (8, 0.2)
    assert cell.generations >= 1 and cell.evaluations > 0 and cell.tuning_s > 0
    assert cell.test_cost_per_s_tuned_planner > 0 and cell.test_cost_per_s_dcfp_planner > 0
    test = [data.sections[0.2][n].with_horizon(8) for n in data.test]
    expected = evaluate(test, cell.tuned_cfp, paper_dcfp("A"), "fast").total_cost
    assert cell.test_cost_per_s_tuned_planner == pytest.approx(
        cost_per_second(expected, test), rel=1e-12
    )
    assert cell.test_dynamics_tuned_planner.duration_s == pytest.approx(
        sum((s.steps - 1) * s.ts for s in test)
    )
    table = table_markdown([cell])
    assert "| 8 | 0.2 | 1.6 |" in table
    png = heat_map([cell], tmp_path / "study.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bags_that_give_no_two_common_windows_are_refused(bags: list[Path]) -> None:
    with pytest.raises(TunerError, match=r"window\(s\) that every Ts covers; the study needs 2"):
        prepare_study_data(bags[:1], TIMES, 12, replace(OPTIONS, max_section_s=60.0), seed=1)


@pytest.mark.slow
def test_the_experiment_options_reach_the_study(bags: list[Path], tmp_path: Path) -> None:
    """--horizons, --sample-times, --sets, --seed and --maxiter each reach the cells."""
    import json

    from lat_tuner.cli.experiment import main

    out = tmp_path / "study"
    argv = ["--data", *map(str, bags), "--horizons", "8,6", "--sample-times", "0.2,0.1"]
    argv += ["--sets", "C", "--seed", "4", "--maxiter", "1", "--popsize", "2", "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads((out / "horizon_study.json").read_text())
    cells = [(c["horizon_steps"], c["sample_time_s"]) for c in summary["cells"]]
    assert cells == [(6, 0.1), (8, 0.1), (6, 0.2), (8, 0.2)]
    assert summary["set"] == "C" and summary["dcfp"] == paper_dcfp("C").__dict__
    assert summary["seed"] == 4 and all(c["generations"] <= 1 for c in summary["cells"])
    assert (out / "horizon_study.png").stat().st_size > 0
    assert "| 8 | 0.2 | 1.6 |" in (out / "horizon_study.md").read_text()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--horizons", "0"], "horizon 0 is not in"),
        (["--horizons", "10,10"], "given twice"),
        (["--sample-times", "0.2,0.3"], "does not divide 0.3 s"),
        (["--horizons", "10", "--sets", "A,B"], "one set per cell, got 2"),
        (["--horizons", "10", "--backend", "dask"], "--backend is not for it"),
    ],
)
def test_bad_study_options_are_one_line(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture, argv: list[str], message: str
) -> None:
    from lat_tuner.cli.experiment import main

    with pytest.raises(SystemExit) as stop:
        main(["--data", *map(str, bags), "--out", str(tmp_path / "o"), *argv])
    assert stop.value.code != 0
    err = capsys.readouterr().err
    assert message in err and err.strip().count("\n") == 0, err


def test_a_failing_savefig_leaves_the_previous_heat_map(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The heat map is written whole or not at all (atomic_write): a savefig that fails
    half-way (a full disk) leaves the plot before byte for byte, and no temporary."""
    import errno

    from matplotlib.figure import Figure

    cell = CellOutcome(
        8, 0.2, CostFunctionParameters(1.0, 1.0, 1.0, 1.0, 1.0), 1.0, 2.0, 1.5,
        cast(DrivingDynamics, None), 1, 1, 0.1,
    )  # fmt: skip  # heat_map reads N, Ts and the tuned test cost only
    path = tmp_path / "study.png"
    path.write_bytes(b"the plot before")

    def half_written(self: Figure, stream: BinaryIO, **_: object) -> None:
        stream.write(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", half_written)
    with pytest.raises(OutputFolderError, match=r"study\.png: No space left on device"):
        heat_map([cell], path)
    assert path.read_bytes() == b"the plot before"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.png"]
