"""``lat_tuner tune``: every option reaches what it is for; bad input is one line;
a SIGKILLed run resumes to the uninterrupted result."""

import errno
import json
import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import pytest
import yaml
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.ride_limits import RideLimit
from lat_sim.closed_loop.section import load_sections, save_section
from lat_tuner.cli import tune as tune_cli
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.report import write_summary
from lat_tuner.search import CMAESSettings, DESettings
from lat_tuner.search.checkpoint import read_checkpoint

Calls = dict[str, list[dict[str, object]]]


class Spy:
    """Wraps a function, recording the arguments of every call."""

    def __init__(self, function: Callable[..., object]) -> None:
        self.function = function
        self.calls: list[tuple[tuple, dict]] = []

    def __call__(self, *args: object, **kwargs: object) -> object:
        self.calls.append((args, kwargs))
        return self.function(*args, **kwargs)


def summary_outputs(out: Path, result: object, data: object, plots: bool = True) -> dict:
    """``write_outputs`` without its closed loops (``report.write_summary``): tuned.yaml,
    and report.json and report.md of the real summary (costs, optimizer, settings, seed,
    backend, data), but no driving dynamics, deviations or plots. Those depend on no
    option but --no-plots; test_report.py tests them, and ``real_run`` (below) and the
    --test-fraction 0 test run the CLI with the real ``write_outputs``."""
    return write_summary(out, result, data)[0]  # type: ignore[arg-type]  # a stand-in result


@pytest.fixture
def quick_outputs(monkeypatch: pytest.MonkeyPatch) -> None:
    """The CLI writes its outputs by :func:`summary_outputs`: for the tests of what the
    options reach, which stop at the report's summary."""
    monkeypatch.setattr(tune_cli, "write_outputs", summary_outputs)


def _spy_on(monkeypatch: pytest.MonkeyPatch) -> dict[str, Spy]:
    out = {}
    for name in ("tune", "load_tuning_data", "write_outputs"):
        out[name] = Spy(getattr(tune_cli, name))
        monkeypatch.setattr(tune_cli, name, out[name])
    return out


@pytest.fixture
def spies(monkeypatch: pytest.MonkeyPatch, quick_outputs: None) -> dict[str, Spy]:
    """tune, load_tuning_data and write_outputs as the CLI calls them, recorded
    (write_outputs: :func:`summary_outputs`)."""
    return _spy_on(monkeypatch)


@pytest.fixture(scope="module")
def real_run(
    tmp_path_factory: pytest.TempPathFactory, small_data: tuple
) -> tuple[Path, Path, dict[str, Spy]]:
    """One run of the CLI with the quick defaults of ``_args`` and everything real (the
    outputs by write_outputs), for the tests that read what it left: (data, out, spies)."""
    root = tmp_path_factory.mktemp("real_run")
    for group, sections in zip(("train", "test"), small_data, strict=True):
        for section in sections:
            save_section(section, root / "data" / group / f"{section.name}.npz")
    out = root / "deep" / "out"
    with pytest.MonkeyPatch.context() as monkeypatch:
        spied = _spy_on(monkeypatch)
        assert tune_cli.main(_args(root / "data", out)) == 0
    return root / "data", out, spied


def _args(prepared: Path, out: Path, **options: str | None) -> list[str]:
    """Quick defaults (2 generations of 5 members, no plot, no progress), overridable;
    an option set to None is left out, a flag is given with value ''."""
    base: dict[str, str | None] = {
        "--data": str(prepared),
        "--dcfp": "A",
        "--out": str(out),
        "--maxiter": "2",
        "--popsize": "1",
        "--quiet": "",
        "--no-plots": "",
    }
    base.update({f"--{k.replace('_', '-')}": v for k, v in options.items()})
    argv: list[str] = []
    for key, value in base.items():
        if value is not None:
            argv += [key] if value == "" else [key, value]
    return argv


def _report(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


@pytest.mark.slow
def test_tune_writes_params_report_and_plot(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "out"
    args = _args(prepared, out, maxiter="4", popsize="3", seed="2", no_plots=None)
    assert tune_cli.main(args) == 0
    printed = capsys.readouterr().out
    assert "train" in printed and "test" in printed and "tuned CFP" in printed
    params = yaml.safe_load((out / "tuned.yaml").read_text())["/**/lat_planner"]["ros__parameters"]
    report = _report(out)
    for name, value in report["tuned_cfp"].items():
        assert params[name] == pytest.approx(value, rel=1e-15)
    assert params["horizon_steps"] == 30 and params["sample_time"] == 0.1
    assert set(report["costs"]) == {"train", "test"}
    train = report["costs"]["train"]
    assert train["tuned_planner"] <= train["dcfp_planner"] * (1 + 1e-9)
    assert len(report["history"]) == report["optimizer"]["generations"] == 4
    assert report["seed"] == 2 and len(report["data"]["train_fingerprint"]) == 64
    assert (out / report["plots"][0]).stat().st_size > 10_000  # no --no-plots: a plot
    # Resuming a finished run changes nothing.
    assert tune_cli.main([*args, "--resume"]) == 0
    assert _report(out)["tuned_cfp"] == report["tuned_cfp"]


@pytest.mark.parametrize(
    ("option", "text", "field", "value"),
    [
        ("seed", "5", "seed", 5),
        ("maxiter", "3", "maxiter", 3),
        ("popsize", "2", "popsize", 2),
        ("tol", "0.25", "tol", 0.25),
        ("atol", "0.5", "atol", 0.5),
        ("strategy", "rand1exp", "strategy", "rand1exp"),
        ("mutation", "0.6", "mutation", 0.6),
        ("mutation", "0.3,0.9", "mutation", (0.3, 0.9)),
        ("recombination", "0.4", "recombination", 0.4),
        ("init", "random", "init", "random"),
    ],
)
def test_each_search_option_reaches_the_settings(
    prepared: Path,
    tmp_path: Path,
    spies: dict[str, Spy],
    option: str,
    text: str,
    field: str,
    value: object,
) -> None:
    out = tmp_path / "out"
    assert tune_cli.main(_args(prepared, out, **{option: text})) == 0
    ((args, _),) = spies["tune"].calls
    assert getattr(args[2], field) == value
    saved = _report(out)["optimizer"]["settings"][field]
    assert saved == (list(value) if isinstance(value, tuple) else value)


@pytest.mark.parametrize(
    ("option", "text", "field", "value"),
    [
        ("seed", "5", "seed", 5),
        ("maxiter", "3", "maxiter", 3),
        ("popsize", "2", "popsize", 2),
        ("tol", "0.25", "tol", 0.25),
        ("atol", "0.5", "atol", 0.5),
        ("sigma0", "0.05", "sigma0", 0.05),
    ],
)
def test_each_cmaes_option_reaches_the_settings(
    prepared: Path,
    tmp_path: Path,
    spies: dict[str, Spy],
    option: str,
    text: str,
    field: str,
    value: object,
) -> None:
    out = tmp_path / "out"
    assert tune_cli.main(_args(prepared, out, optimizer="cmaes", **{option: text})) == 0
    ((args, _),) = spies["tune"].calls
    assert isinstance(args[2], CMAESSettings) and getattr(args[2], field) == value
    assert _report(out)["optimizer"]["settings"][field] == value


def test_optimizer_chooses_the_search_and_the_report_names_it(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy]
) -> None:
    tune_cli.main(_args(prepared, tmp_path / "de", popsize=None))
    tune_cli.main(_args(prepared, tmp_path / "cmaes", optimizer="cmaes", popsize=None))
    de, cmaes = (args[2] for args, _ in spies["tune"].calls)
    assert de == DESettings(maxiter=2) and cmaes == CMAESSettings(maxiter=2)
    for name, evaluations in (("de", 3 * 75), ("cmaes", 2 * 8)):  # DE: + the initial one
        report = _report(tmp_path / name)
        assert report["optimizer"]["name"] == name
        assert report["optimizer"]["evaluations"] == evaluations
        assert report["history"][-1]["evaluations"] == evaluations


def test_a_checkpoint_of_the_other_optimizer_is_refused(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, quick_outputs: None
) -> None:
    out = tmp_path / "o"
    tune_cli.main(_args(prepared, out))
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        tune_cli.main([*_args(prepared, out, optimizer="cmaes"), "--resume"])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is of a differential evolution search (--optimizer de)" in err


def test_seed_also_draws_the_split(prepared: Path, tmp_path: Path, spies: dict[str, Spy]) -> None:
    tune_cli.main(_args(prepared, tmp_path / "o", seed="9"))
    ((args, _),) = spies["load_tuning_data"].calls
    assert args[2] == 9


def test_data_is_loaded_from_the_given_paths(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy]
) -> None:
    tune_cli.main(_args(prepared, tmp_path / "o"))
    ((args, _),) = spies["load_tuning_data"].calls
    assert args[0] == [prepared]
    ((tune_args, _),) = spies["tune"].calls
    assert [s.name for s in tune_args[0]] == [s.name for s in load_sections(prepared / "train")]
    assert _report(tmp_path / "o")["data"]["source"] == str(prepared)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("C", paper_dcfp("C")),
        ("1,2,3,4,5", DesiredCostFunctionParameters(1.0, 2.0, 3.0, 4.0, 5.0)),
    ],
)
def test_dcfp_reaches_tune(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy], text: str, expected: object
) -> None:
    tune_cli.main(_args(prepared, tmp_path / "o", dcfp=text))
    ((args, _),) = spies["tune"].calls
    assert args[1] == expected
    assert _report(tmp_path / "o")["dcfp"] == asdict(expected)  # type: ignore[call-overload]  # report values are JSON objects


def test_out_holds_every_output_and_the_checkpoint(real_run: tuple) -> None:
    _, out, spies = real_run  # --out deep/out: made with its parents
    assert {p.name for p in out.iterdir()} == {
        "tuned.yaml",
        "report.json",
        "report.md",
        "checkpoint.npz",
    }
    ((_, kwargs),) = spies["tune"].calls
    assert kwargs["checkpoint"] == out / "checkpoint.npz"
    assert spies["write_outputs"].calls[0][0][0] == out
    # The real write_outputs: with the closed loops' figures of both planners.
    report = _report(out)
    assert set(report["driving_dynamics"]) == {"definitions", "train", "test"}
    assert set(report["deviations"]) == {"dcfp_planner", "tuned_planner"}


def test_backend_reaches_make_backend(
    prepared: Path, tmp_path: Path, backend_calls: Calls, quick_outputs: None
) -> None:
    tune_cli.main(_args(prepared, tmp_path / "o", backend="reference"))
    assert len(backend_calls["reference"]) == 1
    assert _report(tmp_path / "o")["backend"] == "reference"


def test_scheduler_reaches_the_dask_backend(
    prepared: Path, tmp_path: Path, backend_calls: Calls, quick_outputs: None
) -> None:
    tune_cli.main(_args(prepared, tmp_path / "o", backend="dask", scheduler="tcp://10.9.8.7:8786"))
    assert backend_calls["dask"] == [
        {"args": (), "scheduler": "tcp://10.9.8.7:8786", "workers": None, "settle_s": 0.0}
    ]
    assert _report(tmp_path / "o")["backend"] == "dask"


def test_workers_reach_the_dask_backend(
    prepared: Path, tmp_path: Path, backend_calls: Calls, quick_outputs: None
) -> None:
    tune_cli.main(_args(prepared, tmp_path / "o", backend="dask", workers="3"))
    assert backend_calls["dask"] == [{"args": (), "scheduler": None, "workers": 3, "settle_s": 0.0}]


def test_workers_reach_the_ros_backend(
    prepared: Path, tmp_path: Path, backend_calls: Calls, quick_outputs: None
) -> None:
    tune_cli.main(_args(prepared, tmp_path / "o", backend="ros", workers="2"))
    assert backend_calls["ros"] == [{"args": (), "workers": 2, "settle_s": 0.0}]
    assert _report(tmp_path / "o")["backend"] == "ros"


def test_test_fraction_reaches_the_split(
    small_data: tuple, tmp_path: Path, spies: dict[str, Spy]
) -> None:
    flat = tmp_path / "flat"  # not split yet: the split is made here
    for section in small_data[0] + small_data[1]:
        save_section(section, flat / f"{section.name}.npz")
    tune_cli.main(_args(flat, tmp_path / "o", test_fraction="0.4"))
    ((args, _),) = spies["load_tuning_data"].calls
    assert args[1] == 0.4
    data = _report(tmp_path / "o")["data"]
    assert data["split"] == "made" and len(data["test_sections"]) >= 2


def test_resume_reaches_tune(prepared: Path, tmp_path: Path, spies: dict[str, Spy]) -> None:
    out = tmp_path / "o"
    tune_cli.main(_args(prepared, out))
    tune_cli.main([*_args(prepared, out), "--resume"])
    assert [c[1]["resume"] for c in spies["tune"].calls] == [False, True]


def test_speed_bands_reach_the_schedule_and_its_report(
    tmp_path: Path, capsys: pytest.CaptureFixture, quick_outputs: None
) -> None:
    from lat_sim.data.synthetic import random_sections

    data = tmp_path / "data"  # 5-fold cross-validation needs 5 training sections
    for group, sections in (("train", random_sections(21, 5, duration_s=(6.0, 8.0))),
                            ("test", random_sections(22, 2, duration_s=(6.0, 8.0)))):  # fmt: skip
        for section in sections:
            save_section(section, data / group / f"{section.name}.npz")
    out = tmp_path / "o"
    assert tune_cli.main(_args(data, out, speed_bands="72,81,90")) == 0
    block = _report(out)["speed_schedule"]
    assert block["speed_bands_kmh"] == pytest.approx([72.0, 81.0, 90.0])
    assert block["speed_breakpoints_mps"] == pytest.approx([20.0, 22.5, 25.0])
    assert len(block["cross_validation"]["folds"]) == 5
    assert block["test_by_speed_band"] is not None
    scheduled = yaml.safe_load((out / "tuned_scheduled.yaml").read_text())
    values = scheduled["/**/lat_planner"]["ros__parameters"]
    assert values["speed_breakpoints"] == pytest.approx([20.0, 22.5, 25.0])
    assert len(values["w_heading"]) == 3
    tuned = yaml.safe_load((out / "tuned.yaml").read_text())["/**/lat_planner"]["ros__parameters"]
    assert isinstance(tuned["w_heading"], list) == block["kept"]
    assert "## Speed-scheduled weights" in (out / "report.md").read_text()
    assert "speed schedule: won" in capsys.readouterr().out


def test_no_plots_leaves_the_plot_out(real_run: tuple) -> None:
    _, out, spies = real_run  # _args gives --no-plots
    ((_, kwargs),) = spies["write_outputs"].calls
    assert kwargs["plots"] is False
    report = _report(out)
    assert "plots" not in report and "plot" not in report["driving_dynamics"]
    assert not list(out.glob("*.png"))


def test_quiet_silences_the_progress_bar(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, quick_outputs: None
) -> None:
    tune_cli.main(_args(prepared, tmp_path / "a", quiet=None))
    assert "DE" in capsys.readouterr().err
    tune_cli.main(_args(prepared, tmp_path / "b"))
    assert capsys.readouterr().err == ""
    tune_cli.main(_args(prepared, tmp_path / "c", quiet=None, optimizer="cmaes"))
    assert "CMA-ES" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("options", "message", "code"),
    [
        ({"dcfp": "K"}, "--dcfp must be one of the paper's sets A-J", 2),
        ({"dcfp": "1,2,3,4,-5"}, "DCFP w_curvature_accel must be finite and > 0", 2),
        ({"dcfp": "0,2,3,4,5"}, "DCFP w_lateral_offset must be finite and > 0", 2),
        ({"popsize": "0"}, "popsize must be an integer >= 1, got 0", 2),
        ({"maxiter": "x"}, "argument --maxiter: invalid int value: 'x'", 2),
        ({"mutation": "2.5"}, "mutation must be a number in [0, 2)", 2),
        ({"mutation": "a,b"}, "argument --mutation: not a number in 'a,b'", 2),
        ({"recombination": "1.5"}, "recombination must be a number in [0, 1], got 1.5", 2),
        ({"tol": "-1"}, "tol must be a finite number >= 0, got -1.0", 2),
        ({"workers": "4"}, "--workers is for the dask and ros backends, not inprocess", 2),
        ({"scheduler": "tcp://h:1", "backend": "ros"}, "--scheduler is for the dask backend", 2),
        ({"backend": "dask", "workers": "0"}, "--workers must be an integer >= 1, got 0", 2),
        ({"test_fraction": "1.5"}, "test fraction must be 0 (no test set) or in (0, 1)", 2),
        ({"test_fraction": "0.3"}, "is already split into train/ and test/", 1),
        ({"data": "/nonexistent/dir"}, "/nonexistent/dir: no such file or directory", 1),
        ({"resume": ""}, "no checkpoint to resume from: ", 1),
        ({"optimizer": "pso"}, "argument --optimizer: invalid choice: 'pso'", 2),
        *(
            (
                {"optimizer": "cmaes", option: text},
                f"--{option} is an option of differential evolution (--optimizer de): "
                "it has no meaning for --optimizer cmaes",
                2,
            )
            for option, text in (
                ("strategy", "best1bin"),
                ("mutation", "0.5"),
                ("recombination", "0.7"),
                ("init", "sobol"),
            )
        ),
        (
            {"sigma0": "0.1"},
            "--sigma0 is an option of CMA-ES (--optimizer cmaes): it has no meaning for "
            "--optimizer de",
            2,
        ),
        ({"optimizer": "cmaes", "sigma0": "0"}, "sigma0 must be a number in (0, 1], got 0.0", 2),
        ({"optimizer": "cmaes", "seed": str(2**32)}, "seed must be < 2**32 for CMA-ES", 2),
        ({"optimizer": "cmaes", "popsize": "0"}, "popsize must be an integer >= 1, got 0", 2),
        ({"speed_bands": "60,40"}, "--speed-bands must increase: 60, then 40 km/h", 2),
        ({"speed_bands": "60"}, "--speed-bands needs at least 2 speeds, got 1", 2),
        ({"speed_bands": "a,b"}, "not a list of speeds in km/h: 'a,b'", 2),
        (
            {"speed_bands": "40,60", "validate_ros": ""},
            "--validate-ros replays the single CFP",
            2,
        ),
        (
            {"limit": "jerk=1"},
            "argument --limit: limit 'jerk=1': unknown figure 'jerk'; valid names: "
            "lateral_acceleration_rms, lateral_acceleration_peak, lateral_jerk_rms, "
            "lateral_jerk_peak, offset_peak, time_outside_offset",
            2,
        ),
        ({"limit": "offset_peak"}, "give NAME=VALUE with NAME one of lateral_acc", 2),
        ({"limit": "offset_peak=-1"}, "the limit must be a finite number > 0 m", 2),
        ({"limit": "offset_peak=x"}, "'x' is not a number", 2),
        (
            {"limit": "offset_peak=1", "backend": "ros"},
            "--limit needs each candidate's driving-dynamics figures, which the ros backend",
            2,
        ),
        (
            {"limit": "offset_peak=1", "speed_bands": "40,60"},
            "--speed-bands tunes the schedule on the paper's J without limits",
            2,
        ),
        ({"settle": "-1"}, "argument --settle: must be a number of seconds >= 0", 2),
        ({"settle": "nan"}, "argument --settle: must be a number of seconds >= 0", 2),
        ({"settle": "60"}, "--settle 60 s leaves no row of section", 1),
    ],
)
def test_bad_input_is_one_line_on_stderr(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    backend_calls: Calls,
    options: dict[str, str],
    message: str,
    code: int,
) -> None:
    with pytest.raises(SystemExit) as info:
        tune_cli.main(_args(prepared, tmp_path / "o", **options))
    assert info.value.code == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lat_tuner tune: error: ")
    assert message in err
    assert not any(backend_calls.values())  # refused before a backend was started


def test_a_damaged_checkpoint_is_refused_before_the_backend_starts(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    backend_calls: Calls,
    quick_outputs: None,
) -> None:
    out = tmp_path / "o"
    args = _args(prepared, out, backend="dask", workers="2")
    tune_cli.main(args)
    (out / "checkpoint.npz").write_bytes(b"")
    with pytest.raises(SystemExit) as info:
        tune_cli.main([*args, "--resume"])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err == f"lat_tuner tune: error: checkpoint {out / 'checkpoint.npz'} is empty\n"
    assert len(backend_calls["dask"]) == 1  # only the first run's


def test_a_checkpoint_of_other_settings_is_refused(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, quick_outputs: None
) -> None:
    out = tmp_path / "o"
    tune_cli.main(_args(prepared, out))
    with pytest.raises(SystemExit) as info:
        tune_cli.main([*_args(prepared, out, seed="8", dcfp="B"), "--resume"])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "is of another tuning (differs in: dcfp, seed, x0)" in err


def test_a_figure_limited_twice_is_refused_in_one_line(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    args = [
        *_args(prepared, tmp_path / "o"),
        "--limit",
        "offset_peak=1",
        "--limit",
        "offset_peak=2",
    ]
    with pytest.raises(SystemExit) as info:
        tune_cli.main(args)
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1
    assert "--limit offset_peak is given twice" in err


def test_limits_and_settle_reach_tune_and_the_backend(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy], backend_calls: Calls
) -> None:
    args = _args(prepared, tmp_path / "o", settle="0.5", backend="reference", maxiter="1")
    tune_cli.main([*args, "--limit", "offset_peak=5", "--limit", "lateral_jerk_rms=9"])
    kwargs = spies["tune"].calls[0][1]
    assert kwargs["settle_s"] == 0.5
    assert kwargs["limits"] == (
        RideLimit("lateral_jerk_rms", 9.0),
        RideLimit("offset_peak", 5.0),
    )
    assert backend_calls["reference"][0]["args"] == (0.5,)
    assert _report(tmp_path / "o")["settle_s"] == 0.5


@pytest.mark.parametrize(
    ("again", "differs"),
    [
        (["--limit", "offset_peak=4"], "limits"),
        (["--limit", "offset_peak=5", "--limit", "lateral_jerk_rms=1"], "limits"),
        ([], "limits"),
        (["--limit", "offset_peak=5", "--settle", "0.5"], "settle_s"),
    ],
)
def test_a_resume_with_other_limits_or_settle_is_refused(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    quick_outputs: None,
    again: list[str],
    differs: str,
) -> None:
    out = tmp_path / "o"
    tune_cli.main([*_args(prepared, out), "--limit", "offset_peak=5"])
    with pytest.raises(SystemExit) as info:
        tune_cli.main([*_args(prepared, out), *again, "--resume"])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"is of another tuning (differs in: {differs})" in err


def test_no_feasible_candidate_exits_3_with_the_outputs_marked(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "o"
    with pytest.raises(SystemExit) as info:
        tune_cli.main([*_args(prepared, out), "--limit", "offset_peak=1e-6"])
    assert info.value.code == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(
        "lat_tuner tune: error: no candidate meets the limits on the training data; the "
        "closest (smallest total relative violation) has offset_peak "
    )
    assert "> 1e-06 m" in err and err.endswith("(outputs written, marked infeasible)\n")
    report = _report(out)
    assert report["limits_held"] is False
    assert report["limits"][0]["held_train"] is False
    # The data's two test sections also give small_split; the infeasible entry comes last.
    assert [w["kind"] for w in report["warnings"]] == ["small_split", "infeasible"]
    assert (out / "tuned.yaml").is_file() and "## Limits" in (out / "report.md").read_text()


# A limit below the unconstrained tuning's figure on small_data (0.124 m/s^3 with
# --settle 0.5, dcfp B, seed 7): it binds, and DE and CMA-ES both find feasible candidates.
LIMITED = ["--limit", "lateral_jerk_rms=0.11", "--settle", "0.5"]


def _installed_tune() -> Path:
    """Where ``ros2 run lat_tuner tune`` finds the executable."""
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("lat_tuner")) / "lib" / "lat_tuner" / "tune"


def _without_time(report: dict) -> dict:
    report = json.loads(json.dumps(report))
    for row in report["history"]:
        row.pop("elapsed_s")
    for key in ("runtime_s", "machine"):
        report.pop(key)
    return report


@pytest.mark.slow
@pytest.mark.parametrize(
    ("optimizer", "constrained"),
    [("de", []), ("cmaes", []), ("de", LIMITED), ("cmaes", LIMITED)],
)
def test_a_sigkilled_tuning_resumes_to_the_uninterrupted_result(
    prepared: Path, tmp_path: Path, optimizer: str, constrained: list[str]
) -> None:
    """The measured bug (DE): killed once checkpoint.npz held generation 4, the
    resumed run's train J was 1109.3 against 1210.1 uninterrupted. ``constrained``: a
    tuning with a limit that binds (some candidates of every early generation break it)
    and a settle time, compared generation by generation as well."""
    executable = _installed_tune()
    maxiter, kill_at = 30, 4

    def command(out: Path) -> list[str]:
        options = {"dcfp": "B", "seed": "7", "maxiter": str(maxiter), "popsize": "4"}
        return [
            str(executable),
            *_args(prepared, out, optimizer=optimizer, **options),
            "--tol",
            "0",
            *constrained,
        ]

    full = subprocess.run(command(tmp_path / "full"), capture_output=True, text=True)
    assert full.returncode == 0, full.stderr
    cut = tmp_path / "cut"
    process = subprocess.Popen(command(cut), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    checkpoint = cut / "checkpoint.npz"
    deadline = time.monotonic() + 120
    generation = 0
    while process.poll() is None and time.monotonic() < deadline:
        if checkpoint.is_file():
            generation = read_checkpoint(checkpoint).generation
            if generation >= kill_at:
                os.kill(process.pid, signal.SIGKILL)
                break
        time.sleep(0.002)
    assert process.wait(30) == -signal.SIGKILL, "the run ended before it could be killed"
    saved = read_checkpoint(checkpoint)  # the kill left a whole checkpoint
    assert kill_at <= saved.generation < maxiter and not (cut / "report.json").exists()
    resumed = subprocess.run([*command(cut), "--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    expected, got = _report(tmp_path / "full"), _report(cut)
    # It continued from the checkpoint (the saved generations' times are kept)...
    assert [g["elapsed_s"] for g in got["history"][: saved.generation]] == [
        g.elapsed_s for g in saved.history
    ]
    # ... and reached what the uninterrupted run did, every generation.
    assert _without_time(got) == _without_time(expected)
    assert got["costs"]["train"]["tuned_planner"] == expected["costs"]["train"]["tuned_planner"]


@pytest.fixture
def with_geometry(tmp_path: Path, comma_section: object) -> Path:
    """Four pieces of the comma sample bag's first section (geometry kept), as a
    prepared folder: three to train on, one to test."""
    section = comma_section
    rows = section.steps // 4  # type: ignore[attr-defined]  # a value typed object in the test
    for i in range(4):
        piece = section.rows(i * rows, (i + 1) * rows).renamed(f"comma_{i}")  # type: ignore[attr-defined]  # a value typed object in the test
        save_section(piece, tmp_path / "geo" / ("test" if i == 3 else "train") / f"comma_{i}.npz")
    return tmp_path / "geo"


def test_validate_ros_without_geometry_is_refused_before_tuning(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, backend_calls: Calls
) -> None:
    argv = [*_args(prepared, tmp_path / "v"), "--validate-ros"]
    code, err = _one_line_exit(capsys, lambda: tune_cli.main(argv))
    assert code == 1 and "--validate-ros replays through a planner node" in err
    assert "section synthetic_11_004 has none; nothing was tuned" in err
    assert not any(backend_calls.values()) and not (tmp_path / "v" / "checkpoint.npz").exists()


def test_a_dcfp_whose_planner_j_is_not_finite_is_refused_before_tuning(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, backend_calls: Calls
) -> None:
    argv = _args(prepared, tmp_path / "o", dcfp="1e308,1,1,1,1")
    code, err = _one_line_exit(capsys, lambda: tune_cli.main(argv))
    assert code == 1 and "--dcfp 1e308,1,1,1,1: the DCFP planner's J on the training" in err
    assert "nothing was tuned" in err and not any(backend_calls.values())


def test_validate_ros_reaches_the_validation_and_the_report(
    with_geometry: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, quick_outputs: None
) -> None:
    prepared = with_geometry
    import lat_tuner.validation as validation

    calls: list[tuple] = []

    def fake(sections: list, cfp: object, dcfp: object) -> validation.RosValidation:
        calls.append((sections, cfp, dcfp))
        return validation.RosValidation("/lat_tuner_w0/lat_planner", len(sections), 9, 2.0, 2.0, 0)

    monkeypatch.setattr(validation, "validate_over_ros", fake)
    out = tmp_path / "o"
    tune_cli.main(_args(prepared, out))
    assert not calls and "ros_validation" not in _report(out)
    tune_cli.main([*_args(prepared, tmp_path / "v"), "--validate-ros"])
    (sections, cfp, _), *rest = calls
    assert not rest
    report = _report(tmp_path / "v")
    assert report["ros_validation"]["node"] == "/lat_tuner_w0/lat_planner"
    assert [s.name for s in sections] == report["data"]["test_sections"]
    # The validated CFP is the one in tuned.yaml (scaled like the DCFP).
    assert cfp.w_curvature_accel == pytest.approx(report["tuned_cfp"]["w_curvature_accel"])
    assert "Validation through a planner node" in (tmp_path / "v" / "report.md").read_text()


def test_ctrl_c_while_the_data_load_is_one_line(
    prepared: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    def interrupted(*_args: object, **_kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(tune_cli, "load_tuning_data", interrupted)
    with pytest.raises(SystemExit) as exit_info:
        tune_cli.main(_args(prepared, tmp_path / "o"))
    assert exit_info.value.code == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted while loading the data" in err
    assert not (tmp_path / "o").exists()


def test_test_fraction_0_tunes_one_section_without_a_test_set(
    small_data: tuple, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    one = tmp_path / "one"
    save_section(small_data[0][0], one / "only.npz")
    assert tune_cli.main(_args(one, tmp_path / "o", test_fraction="0")) == 0
    report = _report(tmp_path / "o")
    assert report["data"]["split"] == "none (no test set)"
    assert report["data"]["train_sections"] == ["only"] and report["costs"]["test"] is None
    assert "deviations" not in report
    assert "no test set" in (tmp_path / "o" / "report.md").read_text()
    assert "no test set (--test-fraction 0)" in capsys.readouterr().out


def test_the_table_gives_the_test_change_with_its_interval_and_the_warnings(
    prepared: Path, tmp_path: Path, quick_outputs: None, capsys: pytest.CaptureFixture
) -> None:
    assert tune_cli.main(_args(prepared, tmp_path / "o")) == 0
    printed = capsys.readouterr()
    report = _report(tmp_path / "o")
    block = report["test_change"]
    low, high = block["ci95"]
    line = next(t for t in printed.out.splitlines() if t.startswith("test change"))
    assert line.startswith(f"test change {100 * block['relative']:+.2f} % (95 % interval ")
    assert f"{100 * low:+.2f} to {100 * high:+.2f} %" in line and "2 test sections" in line
    # Two test sections of a given split: small_split, one line under the table.
    assert [w["kind"] for w in report["warnings"]] == ["small_split"]
    (warned,) = [t for t in printed.out.splitlines() if t.startswith("warning: ")]
    assert warned == f"warning: small_split: {report['warnings'][0]['message']}"


def _one_line_exit(capsys: pytest.CaptureFixture, call: Callable[[], object]) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exit_info:
        call()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return int(exit_info.value.code), err


def test_a_second_tuning_into_the_same_out_is_refused_naming_the_first(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from lat_sim.output_files import folder_lock

    out = tmp_path / "o"
    with folder_lock(out, "lat_tuner tune"):  # the first run, still tuning
        code, err = _one_line_exit(capsys, lambda: tune_cli.main(_args(prepared, out)))
    assert code == 1 and "is being written by lat_tuner tune (pid" in err
    assert not (out / "report.json").exists()


def test_a_run_without_resume_keeps_another_runs_checkpoint(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, quick_outputs: None
) -> None:
    out = tmp_path / "o"
    tune_cli.main(_args(prepared, out))
    before = (out / "checkpoint.npz").read_bytes()
    capsys.readouterr()
    code, err = _one_line_exit(capsys, lambda: tune_cli.main(_args(prepared, out, seed="3")))
    assert code == 1 and "holds the checkpoint of an earlier tuning" in err and "--resume" in err
    assert (out / "checkpoint.npz").read_bytes() == before


def test_out_that_is_a_file_or_not_writable_is_refused_before_tuning(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    backend_calls: Calls,
    full_disk: object,
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("")
    code, err = _one_line_exit(capsys, lambda: tune_cli.main(_args(prepared, afile)))
    assert code == 1 and "exists and is not a folder" in err
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root ignores modes: the kernel's refusal injected
            full_disk.fill(locked, errno.EACCES)  # type: ignore[attr-defined]  # the full_disk fixture is typed object
        code, err = _one_line_exit(capsys, lambda: tune_cli.main(_args(prepared, locked / "out")))
    finally:
        locked.chmod(0o700)
    assert code == 1 and "Permission denied" in err and str(locked / "out") in err
    code, err = _one_line_exit(capsys, lambda: tune_cli.main(_args(prepared, Path("/proc/x"))))
    assert code == 1 and "cannot write to /proc/x" in err
    assert not any(backend_calls.values())


def test_a_full_disk_is_one_line_before_tuning(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, full_disk: object
) -> None:
    full_disk.fill(tmp_path)  # type: ignore[attr-defined]  # the full_disk fixture is typed object
    out = tmp_path / "t"
    code, err = _one_line_exit(capsys, lambda: tune_cli.main(_args(prepared, out)))
    assert code == 1 and f"--out: cannot write to {out}: No space left on device" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]


def test_a_disk_full_at_the_report_keeps_the_old_one_and_resume_writes_it(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
    full_disk: object,
    quick_outputs: None,
) -> None:
    out = tmp_path / "t"
    assert tune_cli.main(_args(prepared, out)) == 0
    old = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "checkpoint.npz").unlink()  # a new tuning into the old folder
    real = tune_cli.write_outputs

    def full_then_write(*args: object, **kwargs: object) -> object:
        full_disk.fill(out)  # type: ignore[attr-defined]  # the full_disk fixture is typed object
        return real(*args, **kwargs)  # type: ignore[operator]  # the wrapped callable is typed object in the test

    monkeypatch.setattr(tune_cli, "write_outputs", full_then_write)
    capsys.readouterr()
    code, err = _one_line_exit(capsys, lambda: tune_cli.main(_args(prepared, out, seed="4")))
    assert code == 1 and "No space left on device" in err and "--resume writes the report" in err
    now = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {k: v for k, v in now.items() if k != "checkpoint.npz"} == {
        k: v for k, v in old.items() if k != "checkpoint.npz"
    }  # the old report, byte for byte, and nothing half-written beside it
    full_disk.free()  # type: ignore[attr-defined]  # the full_disk fixture is typed object
    monkeypatch.setattr(tune_cli, "write_outputs", real)
    assert tune_cli.main(_args(prepared, out, seed="4", resume="")) == 0
    assert _report(out)["seed"] == 4


def test_a_full_disk_at_a_checkpoint_is_one_line_and_the_last_one_is_kept(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
    full_disk: object,
    quick_outputs: None,
) -> None:
    out = tmp_path / "t"
    real = tune_cli.tune

    def fill_after_first(*args: object, **kwargs: object) -> object:
        seen = kwargs.pop("on_generation")

        def on_generation(record: object, best: object) -> None:
            seen(record, best)  # type: ignore[operator]  # the wrapped callable is typed object in the test
            full_disk.fill(out)  # type: ignore[attr-defined]  # the full_disk fixture is typed object

        return real(*args, on_generation=on_generation, **kwargs)  # type: ignore[operator]  # the wrapped callable is typed object in the test

    monkeypatch.setattr(tune_cli, "tune", fill_after_first)
    code, err = _one_line_exit(capsys, lambda: tune_cli.main(_args(prepared, out, maxiter="3")))
    assert code == 1 and "checkpoint.npz: No space left on device" in err and "--resume" in err
    assert read_checkpoint(out / "checkpoint.npz").generation == 1
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.npz"]


def test_a_salvaged_bag_is_warned_about_and_in_the_report(
    tmp_path: Path, capsys: pytest.CaptureFixture, quick_outputs: None
) -> None:
    from lat_sim.data.bag_writer import write_raw_bag
    from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive

    drive, _ = synthetic_drive(3, SyntheticDriveOptions(duration_s=30.0))
    bag = write_raw_bag(tmp_path / "cut", drive)
    (file,) = bag.glob("*.mcap")
    with file.open("r+b") as stream:
        stream.truncate(int(file.stat().st_size * 0.6))
    out = tmp_path / "o"
    assert tune_cli.main(_args(bag, out, test_fraction="0")) == 0
    err = capsys.readouterr().err
    assert f"lat_tuner tune: warning: bag {bag} is truncated (salvaged): read " in err
    ((warning),) = _report(out)["warnings"]
    assert warning["kind"] == "salvaged_bag" and "lost" in warning["message"]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "status", "word"), [("SIGTERM", 143, "terminated"), ("SIGINT", 130, "interrupted")]
)
def test_a_signal_during_the_search_is_one_line_and_keeps_the_checkpoint(
    prepared: Path, tmp_path: Path, name: str, status: int, word: str
) -> None:
    """SIGTERM (exit 143) and SIGINT (130) while generations run: one line naming the
    checkpoint, no traceback, within 2 s; the checkpoint is whole and --resume finishes."""
    executable = _installed_tune()
    out = tmp_path / "o"
    command = [
        str(executable),
        *_args(prepared, out, dcfp="B", seed="7", maxiter="40", popsize="4"),
        "--tol",
        "0",
    ]
    process = subprocess.Popen(
        command,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    checkpoint = out / "checkpoint.npz"
    deadline = time.monotonic() + 120
    while process.poll() is None and time.monotonic() < deadline:
        if checkpoint.is_file() and read_checkpoint(checkpoint).generation >= 2:
            break
        time.sleep(0.005)
    assert process.poll() is None, "the run ended before the signal"
    process.send_signal(getattr(signal, name))
    sent = time.monotonic()
    _, err = process.communicate(timeout=30)
    assert process.returncode == status, err
    assert time.monotonic() - sent < 2.0
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"lat_tuner tune: error: {word}; the last complete generation is saved")
    assert read_checkpoint(checkpoint).generation >= 2  # whole
    resumed = subprocess.run([*command, "--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert _report(out)["optimizer"]["generations"] == 40
