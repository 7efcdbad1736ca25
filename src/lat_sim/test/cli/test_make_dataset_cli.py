"""``lat_sim make_dataset`` (lat_sim.cli.make_dataset): a small seeded dataset
of raw bags, prepared and split, with its statistics; never over an old one; the
lane-error levels of ``--heading-std`` / ``--curvature-std`` reach the drives."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lat_sim.cli import make_dataset
from lat_sim.closed_loop.section import load_sections
from lat_sim.data.bag_types import RawDrive
from lat_sim.data.drives import CALIBRATED_ODOMETRY_NOISE, DEFAULT_PERCEPTION
from lat_sim.data.perception import PerceptionErrorModel
from lat_sim.errors import SimError


@pytest.mark.slow
def test_small_dataset_is_made_prepared_and_split(tmp_path: Path) -> None:
    out = tmp_path / "dataset"
    assert make_dataset.main(["-o", str(out), "--seed", "6", "--duration", "20"]) == 0
    stats = json.loads((out / "dataset.json").read_text())
    train, test = (
        load_sections(out / "prepared" / "train"),
        load_sections(out / "prepared" / "test"),
    )
    assert train and test
    assert stats["sections"] == len(train) + len(test)
    assert stats["drives"] == len(list((out / "bags").iterdir()))
    assert stats["duration_s"] == pytest.approx(sum((s.steps - 1) * s.ts for s in train + test))
    assert 40.0 <= stats["speed_kmh"][0] <= stats["speed_kmh"][1] <= 100.0 * 1.11
    assert stats["lane_error"] == {
        "heading_std_rad": DEFAULT_PERCEPTION.heading_std_rad,
        "curvature_std_1pm": DEFAULT_PERCEPTION.curvature_std_1pm,
    }


def _perception_given(argv: list[str], monkeypatch: pytest.MonkeyPatch) -> PerceptionErrorModel:
    """The perception model ``main(argv)`` hands to dataset_drives (stopped right there)."""
    seen: list[PerceptionErrorModel] = []

    def capture(*args: Any) -> list[RawDrive]:
        seen.append(args[2])
        raise SimError("stop here")

    monkeypatch.setattr(make_dataset, "dataset_drives", capture)
    with pytest.raises(SystemExit):
        make_dataset.main(argv)
    (perception,) = seen
    return perception


@pytest.mark.parametrize(
    ("option", "field"),
    [("--heading-std", "heading_std_rad"), ("--curvature-std", "curvature_std_1pm")],
)
def test_a_lane_error_level_reaches_the_drives_and_nothing_else_changes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, option: str, field: str
) -> None:
    default = _perception_given(["-o", str(tmp_path / "a")], monkeypatch)
    assert default == DEFAULT_PERCEPTION
    given = _perception_given(["-o", str(tmp_path / "b"), option, "2.5e-4"], monkeypatch)
    assert given == dataclasses.replace(DEFAULT_PERCEPTION, **{field: 2.5e-4})


def test_a_negative_lane_error_level_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    with pytest.raises(SystemExit) as info:
        make_dataset.main(["-o", str(tmp_path), "--curvature-std", "-0.0001"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--curvature-std must be >= 0, got -0.0001" in err


def test_the_lane_errors_of_the_same_drives_scale_with_the_level() -> None:
    """Same seed, heading error alone at 1x and 2x: the same roads, lane points off the
    exact ones by twice as much (the error processes' draws do not depend on the level)."""
    alone = dataclasses.replace(DEFAULT_PERCEPTION.exact(), heading_std_rad=4e-3)
    exact, once, twice = (
        make_dataset.dataset_drives(4, 40.0, model, None)
        for model in (
            DEFAULT_PERCEPTION.exact(),
            alone,
            dataclasses.replace(alone, heading_std_rad=8e-3),
        )
    )
    assert len(exact) == len(once) == len(twice)
    for e, a, b in zip(exact, once, twice, strict=True):
        np.testing.assert_array_equal(e.odometry.x_m, b.odometry.x_m)
        for le, la, lb in zip(e.lanes, a.lanes, b.lanes, strict=True):
            np.testing.assert_allclose(
                lb.points_xy - le.points_xy, 2.0 * (la.points_xy - le.points_xy), atol=1e-9
            )
        assert np.abs(a.lanes[-1].points_xy - e.lanes[-1].points_xy).max() > 0.01


def test_an_existing_dataset_is_not_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    (tmp_path / "bags").mkdir()
    with pytest.raises(SystemExit) as info:
        make_dataset.main(["-o", str(tmp_path)])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already holds a dataset; remove it first" in err


def test_drives_mix_rural_roads_and_carry_the_calibrated_errors() -> None:
    drives = make_dataset.dataset_drives(3, 300.0)
    again = make_dataset.dataset_drives(3, 300.0)
    assert len(drives) == len(again) >= 6
    for a, b in zip(drives, again, strict=True):
        np.testing.assert_array_equal(a.odometry.yaw_rate_radps, b.odometry.yaw_rate_radps)
    top_kmh = np.array([d.odometry.speed_mps.max() * 3.6 for d in drives])
    rural = top_kmh <= make_dataset.RURAL_SPEED_KMH[1]
    assert rural.any() and not rural.all()
    assert np.all(top_kmh <= 100.0 + 1e-9)
    exact = make_dataset.dataset_drives(3, 300.0, PerceptionErrorModel(), None)
    differences = [
        np.std(d.odometry.yaw_rate_radps - e.odometry.yaw_rate_radps)
        for d, e in zip(drives, exact, strict=True)
    ]
    np.testing.assert_allclose(differences, CALIBRATED_ODOMETRY_NOISE.yaw_rate_std_radps, rtol=0.1)


@pytest.mark.parametrize("at", ["bags", "prepare"])
def test_ctrl_c_keeps_nothing_names_make_dataset_and_a_killed_runs_leftovers_go(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, at: str
) -> None:
    """Before: a killed run left bags, a staging folder and a lock, and the rerun was
    refused ("already holds a dataset"); Ctrl-C in the preparation printed
    ``lat_sim prepare: error: ...``."""
    out = tmp_path / "dataset"
    stale = tmp_path / ".dataset.staging-999999999-x" / "dataset" / "bags"  # a killed run's
    stale.mkdir(parents=True)
    (tmp_path / ".dataset.lock").write_text("lat_sim make_dataset (pid 999999999)\n")
    real_bag, real_prepare = make_dataset.write_raw_bag, make_dataset.prepare_cli.prepare
    written: list[Path] = []

    def bag_then_ctrl_c(path: Path, drive: object) -> Path:
        written.append(real_bag(path, drive))  # type: ignore[arg-type]  # a test double passed where the real type is declared
        if at == "bags":
            raise KeyboardInterrupt
        return written[-1]

    def prepare_ctrl_c(argv: list[str]) -> int:
        real_prepare([*argv[:1], "-o", argv[argv.index("-o") + 1]])  # a section written
        raise KeyboardInterrupt

    monkeypatch.setattr(make_dataset, "write_raw_bag", bag_then_ctrl_c)
    monkeypatch.setattr(make_dataset.prepare_cli, "prepare", prepare_ctrl_c)
    with pytest.raises(SystemExit) as info:
        make_dataset.main(["-o", str(out), "--seed", "6", "--duration", "20"])
    err = capsys.readouterr().err
    assert info.value.code == 130 and err.count("\n") == 1, err
    assert err == f"lat_sim make_dataset: error: interrupted; nothing kept in {out}\n"
    assert written and list(tmp_path.iterdir()) == []  # no bags, staging, lock or dataset
