"""``lat_tuner experiment``: every option reaches what it is for; bad input is one line."""

import json
from collections.abc import Callable
from pathlib import Path

import pytest
from lat_tuner.cli import experiment as experiment_cli
from lat_tuner.cli.experiment import parse_sets
from lat_tuner.search import CMAESSettings, DESettings

Calls = dict[str, list[dict[str, object]]]


class Spy:
    def __init__(self, function: Callable[..., object]) -> None:
        self.function = function
        self.calls: list[tuple[tuple, dict]] = []

    def __call__(self, *args: object, **kwargs: object) -> object:
        self.calls.append((args, kwargs))
        return self.function(*args, **kwargs)


@pytest.fixture
def spies(monkeypatch: pytest.MonkeyPatch) -> dict[str, Spy]:
    out = {}
    for name in ("run_experiment", "load_tuning_data", "generate_dcfps"):
        out[name] = Spy(getattr(experiment_cli, name))
        monkeypatch.setattr(experiment_cli, name, out[name])
    return out


def _args(prepared: Path, out: Path, **options: str | None) -> list[str]:
    base: dict[str, str | None] = {
        "--data": str(prepared),
        "--sets": "A",
        "--out": str(out),
        "--maxiter": "2",
        "--popsize": "1",
    }
    base.update({f"--{k.replace('_', '-')}": v for k, v in options.items()})
    argv: list[str] = []
    for key, value in base.items():
        if value is not None:
            argv += [key] if value == "" else [key, value]
    return argv


def test_sets_parse_ranges_lists_and_all() -> None:
    assert parse_sets("A-C") == ["A", "B", "C"]
    assert parse_sets("a,c,f") == ["A", "C", "F"]
    assert parse_sets("all") == list("ABCDEFGHIJ")
    assert parse_sets("A-B,J") == ["A", "B", "J"]


def test_experiment_tables_the_paper_sets(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "exp"
    assert experiment_cli.main(_args(prepared, out, sets="A,C", seed="1", popsize="3")) == 0
    printed = capsys.readouterr().out
    assert "| A |" in printed and "| C |" in printed
    assert "-9.18 %" in printed and "-15.32 %" in printed  # the paper's changes beside ours
    summary = json.loads((out / "experiment.json").read_text())
    assert [s["set"] for s in summary["sets"]] == ["A", "C"]
    for record in summary["sets"]:
        assert record["test_cost_dcfp_planner"] > 0 and record["generations"] == 2
        for planner in ("dcfp", "tuned"):
            for kind in ("mean", "max"):
                assert len(record[f"test_{kind}_abs_deviations_{planner}_planner"]) == 4
    assert "Mean absolute deviations on test" in printed
    assert (out / "experiment.md").read_text().startswith("# Experiment")


def test_data_and_seed_reach_the_loading_and_the_search(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy]
) -> None:
    experiment_cli.main(_args(prepared, tmp_path / "o", seed="6"))
    ((args, kwargs),) = spies["load_tuning_data"].calls
    assert args[0] == [prepared] and kwargs["seed"] == 6
    ((run_args, _),) = spies["run_experiment"].calls
    assert [s.seed for s in run_args[2]] == [6]
    assert json.loads((tmp_path / "o" / "experiment.json").read_text())["seed"] == 6


def test_sets_reach_the_experiment(prepared: Path, tmp_path: Path, spies: dict[str, Spy]) -> None:
    experiment_cli.main(_args(prepared, tmp_path / "o", sets="B-C"))
    ((args, _),) = spies["run_experiment"].calls
    assert [name for name, _ in args[1]] == ["B", "C"]


def test_generate_draws_that_many_sets_with_the_seed(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy]
) -> None:
    experiment_cli.main(_args(prepared, tmp_path / "o", sets=None, generate="2", seed="4"))
    ((args, _),) = spies["generate_dcfps"].calls
    assert args[1:] == (2, 4)
    summary = json.loads((tmp_path / "o" / "experiment.json").read_text())
    assert [s["set"] for s in summary["sets"]] == ["G1", "G2"]


@pytest.mark.parametrize(
    ("option", "text", "field", "value"),
    [
        ("maxiter", "3", "maxiter", 3),
        ("popsize", "2", "popsize", 2),
        ("tol", "0.3", "tol", 0.3),
        ("atol", "0.1", "atol", 0.1),
        ("strategy", "best2bin", "strategy", "best2bin"),
        ("mutation", "0.2,0.4", "mutation", (0.2, 0.4)),
        ("recombination", "0.9", "recombination", 0.9),
        ("init", "halton", "init", "halton"),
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
    experiment_cli.main(_args(prepared, tmp_path / "o", **{option: text}))
    ((args, _),) = spies["run_experiment"].calls
    (settings,) = args[2]
    assert getattr(settings, field) == value
    saved = json.loads((tmp_path / "o" / "experiment.json").read_text())["settings"]["de"][field]
    assert saved == (list(value) if isinstance(value, tuple) else value)


def test_backend_options_reach_the_backend_constructors(
    prepared: Path, tmp_path: Path, backend_calls: Calls
) -> None:
    experiment_cli.main(_args(prepared, tmp_path / "a", backend="dask", scheduler="tcp://h:1"))
    experiment_cli.main(_args(prepared, tmp_path / "b", backend="dask", workers="3"))
    experiment_cli.main(_args(prepared, tmp_path / "c", backend="ros", workers="2"))
    experiment_cli.main(_args(prepared, tmp_path / "d", backend="reference"))
    assert backend_calls["dask"] == [
        {"args": (), "scheduler": "tcp://h:1", "workers": None, "settle_s": 0.0},
        {"args": (), "scheduler": None, "workers": 3, "settle_s": 0.0},
    ]
    assert backend_calls["ros"] == [{"args": (), "workers": 2, "settle_s": 0.0}]
    assert len(backend_calls["reference"]) == 1
    summary = json.loads((tmp_path / "c" / "experiment.json").read_text())
    assert summary["backend"] == "ros"


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"sets": "A-Q"}, "--sets: 'A-Q' is not a range of the sets A-J"),
        ({"sets": "K"}, "--sets: 'K' is not one of the paper's sets A-J"),
        ({"generate": "0", "sets": None}, "--generate must be >= 1, got 0"),
        ({"generate": "2"}, "--sets and --generate exclude each other"),
        ({"popsize": "0"}, "popsize must be an integer >= 1, got 0"),
        ({"strategy": "best9"}, "argument --strategy: invalid choice: 'best9'"),
        ({"workers": "2"}, "--workers is for the dask and ros backends, not inprocess"),
        ({"optimizer": "de,pso"}, "argument --optimizer: 'pso' is not an optimizer"),
        ({"optimizer": "de,de"}, "argument --optimizer: an optimizer is named twice"),
        (
            {"optimizer": "cmaes", "strategy": "best2bin"},
            "--strategy is an option of differential evolution (--optimizer de): it has no "
            "meaning for --optimizer cmaes",
        ),
        ({"sigma0": "0.3"}, "--sigma0 is an option of CMA-ES (--optimizer cmaes)"),
        ({"limit": "jerk=2"}, "unknown figure 'jerk'; valid names: lateral_acceleration_rms"),
        ({"limit": "offset_peak=1", "backend": "ros"}, "which the ros backend does not give"),
        ({"settle": "-2"}, "argument --settle: must be a number of seconds >= 0"),
        ({"limit": "offset_peak=1", "horizons": "20"}, "not the horizon study"),
    ],
)
def test_bad_input_is_one_line_on_stderr(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    options: dict[str, str | None],
    message: str,
) -> None:
    with pytest.raises(SystemExit) as info:
        experiment_cli.main(_args(prepared, tmp_path / "o", **options))
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lat_tuner experiment: error: ")
    assert message in err


def test_optimizer_runs_each_named_optimizer_on_every_set(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy], capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "o"
    options = {"sets": "A,B", "optimizer": "de,cmaes", "strategy": "rand1bin", "sigma0": "0.1"}
    assert experiment_cli.main(_args(prepared, out, **options)) == 0
    ((args, _),) = spies["run_experiment"].calls
    de, cmaes = args[2]
    assert isinstance(de, DESettings) and de.strategy == "rand1bin"  # each gets its own options
    assert isinstance(cmaes, CMAESSettings) and cmaes.sigma0 == 0.1 and cmaes.maxiter == 2
    summary = json.loads((out / "experiment.json").read_text())
    assert summary["optimizers"] == ["de", "cmaes"]
    assert summary["settings"]["cmaes"]["sigma0"] == 0.1
    rows = [(r["set"], r["optimizer"]) for r in summary["sets"]]
    assert rows == [("A", "de"), ("A", "cmaes"), ("B", "de"), ("B", "cmaes")]
    for record in summary["sets"]:
        assert record["evaluations"] == record["history"][-1]["evaluations"] > 0
        assert record["best_train_cost"] == record["history"][-1]["best_cost"]
    printed = capsys.readouterr().out
    assert "| A | cmaes |" in printed and "evaluations to 0.5 %, de" in printed


def test_the_default_optimizer_is_de_alone(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy], capsys: pytest.CaptureFixture
) -> None:
    experiment_cli.main(_args(prepared, tmp_path / "o"))
    ((args, _),) = spies["run_experiment"].calls
    assert [type(s) for s in args[2]] == [DESettings]
    assert "evaluations to 0.5 %" not in capsys.readouterr().out


def test_limits_and_settle_reach_each_tuning_and_the_record(
    prepared: Path, tmp_path: Path, spies: dict[str, Spy]
) -> None:
    from lat_sim.closed_loop.ride_limits import RideLimit

    out = tmp_path / "o"
    experiment_cli.main([*_args(prepared, out), "--limit", "offset_peak=5", "--settle", "0.5"])
    ((_, kwargs),) = spies["run_experiment"].calls
    assert kwargs["limits"] == (RideLimit("offset_peak", 5.0),)
    assert kwargs["settle_s"] == 0.5
    summary = json.loads((out / "experiment.json").read_text())
    assert summary["limits"] == {"offset_peak": 5.0} and summary["settle_s"] == 0.5
    (record,) = summary["sets"]
    assert record["limits_held"] is True
    assert record["train_figures"]["offset_peak"] <= 5.0


def test_limit_sweep_tunes_the_set_under_each_value_and_writes_the_curve(
    prepared: Path, tmp_path: Path
) -> None:
    out = tmp_path / "sweep"
    code = experiment_cli.main(
        [*_args(prepared, out, maxiter="4"), "--limit-sweep", "lateral_jerk_rms=0.3,0.1"]
    )
    assert code == 0
    record = json.loads((out / "limit_sweep.json").read_text())
    assert record["set"] == "A" and record["limit"] == "lateral_jerk_rms"
    points = record["points"]
    assert [p["value"] for p in points] == [None, 0.1, 0.3]  # without the limit, then sorted
    assert points[0]["held"] is None
    for point in points[1:]:
        assert point["held"] == (point["train_figure"] <= point["value"])
        assert point["train_cost"] > 0 and point["test_cost"] > 0
    assert (out / "limit_sweep.png").stat().st_size > 0
    assert "| limit lateral_jerk_rms (m/s^3) |" in (out / "limit_sweep.md").read_text()


@pytest.mark.parametrize(
    ("sweep", "extra", "message"),
    [
        ("jerk=1,2", [], "unknown figure 'jerk'; valid names: lateral_acceleration_rms"),
        ("offset_peak=1,x", [], "'x' is not a number"),
        ("offset_peak=1,1", [], "a value is given twice"),
        ("offset_peak", [], "give NAME=VALUE"),
        ("offset_peak=1", ["--sets", "A,B"], "takes one set in --sets"),
        ("offset_peak=1", ["--limit", "offset_peak=2"], "--limit-sweep tunes one paper set"),
    ],
)
def test_a_bad_limit_sweep_is_one_line(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    sweep: str,
    extra: list[str],
    message: str,
) -> None:
    with pytest.raises(SystemExit) as info:
        experiment_cli.main([*_args(prepared, tmp_path / "o"), "--limit-sweep", sweep, *extra])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def _one_line_exit(capsys: pytest.CaptureFixture, argv: list[str]) -> tuple[int, str]:
    with pytest.raises(SystemExit) as info:
        experiment_cli.main(argv)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("lat_tuner experiment: error: ")
    return int(info.value.code), err


def test_an_out_that_cannot_be_written_is_refused_before_tuning(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    spies: dict[str, Spy],
    full_disk: object,
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("kept")
    code, err = _one_line_exit(capsys, _args(prepared, afile))
    assert code == 1 and "exists and is not a folder" in err and afile.read_text() == "kept"
    code, err = _one_line_exit(capsys, _args(prepared, Path("/proc/x")))
    assert code == 1 and "cannot write to /proc/x" in err
    (tmp_path / "full").mkdir()
    full_disk.fill(tmp_path / "full")  # type: ignore[attr-defined]  # the full_disk fixture is typed object
    code, err = _one_line_exit(capsys, _args(prepared, tmp_path / "full" / "o"))
    assert code == 1 and "No space left on device" in err
    assert not spies["load_tuning_data"].calls and not spies["run_experiment"].calls


def test_a_second_experiment_into_one_out_is_refused(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, spies: dict[str, Spy]
) -> None:
    from lat_sim.output_files import folder_lock

    out = tmp_path / "o"
    with folder_lock(out, "lat_tuner experiment"):  # the first one, still tuning
        code, err = _one_line_exit(capsys, _args(prepared, out))
    assert code == 1 and "is being written by lat_tuner experiment (pid" in err
    assert not spies["run_experiment"].calls and not out.exists()


def test_an_earlier_experiment_is_kept_unless_resumed_and_resume_checks_it(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "o"
    assert experiment_cli.main(_args(prepared, out)) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert Path("checkpoints/draw_1/A_de.npz") in before
    capsys.readouterr()
    code, err = _one_line_exit(capsys, _args(prepared, out))
    assert code == 1 and "holds an earlier experiment" in err and "--resume" in err
    code, err = _one_line_exit(capsys, _args(prepared, out, seed="5", resume=""))
    assert code == 1 and "holds another experiment (its settings, seed differ" in err
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    code, err = _one_line_exit(capsys, _args(prepared, tmp_path / "new", resume=""))
    assert code == 1 and "holds no experiment to continue" in err
    # Resuming a finished experiment gives its results again, without a generation.
    assert experiment_cli.main(_args(prepared, out, resume="")) == 0
    again = json.loads((out / "experiment.json").read_text())
    first = json.loads(before[Path("experiment.json")])
    assert _costs(again) == _costs(first)


def _costs(summary: dict) -> list[tuple]:
    """What a resumed experiment must give bit for bit (times may differ)."""
    return [
        (
            draw["draw"],
            record["set"],
            record["optimizer"],
            record["test_cost_dcfp_planner"],
            record["test_cost_tuned_planner"],
            record["best_train_cost"],
            tuple(record["tuned_cfp"].values()),
            tuple(g["best_cost"] for g in record["history"]),
        )
        for draw in summary["repeats"]
        for record in draw["sets"]
    ]


def test_a_full_disk_at_the_end_keeps_the_old_outputs_and_resume_writes_them(
    prepared: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
    full_disk: object,
) -> None:
    out = tmp_path / "o"
    assert experiment_cli.main(_args(prepared, out)) == 0
    old = {name: (out / name).read_bytes() for name in ("experiment.json", "experiment.md")}
    real = experiment_cli.repeats_summary

    def full_then(*args: object, **kwargs: object) -> object:
        full_disk.fill(out)  # type: ignore[attr-defined]  # the full_disk fixture is typed object
        return real(*args, **kwargs)  # type: ignore[operator]  # the wrapped callable is typed object in the test

    monkeypatch.setattr(experiment_cli, "repeats_summary", full_then)
    capsys.readouterr()
    code, err = _one_line_exit(capsys, _args(prepared, out, resume="", popsize="2"))
    assert code == 1  # other options: refused before anything is written
    code, err = _one_line_exit(capsys, _args(prepared, out, resume=""))
    assert code == 1 and "experiment.md: No space left on device" in err and "--resume" in err
    assert {name: (out / name).read_bytes() for name in old} == old
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    full_disk.free()  # type: ignore[attr-defined]  # the full_disk fixture is typed object
    monkeypatch.setattr(experiment_cli, "repeats_summary", real)
    assert experiment_cli.main(_args(prepared, out, resume="")) == 0


def test_a_failure_at_the_second_file_keeps_both_old_files(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    """experiment.md and experiment.json are one set: the json failing after the md was
    written leaves the old md too (not a new table beside an old record)."""
    out = tmp_path / "o"
    assert experiment_cli.main(_args(prepared, out)) == 0
    old = {name: (out / name).read_bytes() for name in ("experiment.json", "experiment.md")}
    real = experiment_cli.atomic_write_text

    def json_fails(path: Path, text: str) -> None:
        if Path(path).name == "experiment.json":  # as atomic_write_text says a full disk
            from lat_sim.output_files import OutputFolderError

            raise OutputFolderError(f"cannot write {path}: No space left on device")
        real(path, text + "<!-- this run's -->\n")  # a resume's table is the same bytes

    monkeypatch.setattr(experiment_cli, "atomic_write_text", json_fails)
    capsys.readouterr()
    code, err = _one_line_exit(capsys, _args(prepared, out, resume=""))
    assert code == 1 and "No space left on device" in err, err
    assert {name: (out / name).read_bytes() for name in old} == old
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


@pytest.fixture(scope="module")
def many_short(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 short sections in one folder: enough for split seeds to draw different splits
    (seeds 4 and 5 do, 5 and 6 find the same best split)."""
    from lat_sim.closed_loop.section import save_section
    from lat_sim.data.synthetic import random_sections

    folder = tmp_path_factory.mktemp("many_short")
    for section in random_sections(11, 20, duration_s=(3.0, 4.0)):
        save_section(section, folder / f"{section.name}.npz")
    return folder


def test_repeats_draw_that_many_splits_and_summarise_their_spread(
    many_short: Path, tmp_path: Path, capsys: pytest.CaptureFixture, spies: dict[str, Spy]
) -> None:
    import numpy as np

    out = tmp_path / "o"
    assert experiment_cli.main(_args(many_short, out, sets="A", repeats="3", seed="4")) == 0
    captured = capsys.readouterr()
    summary = json.loads((out / "experiment.json").read_text())
    draws = summary["repeats"]
    assert [d["split_seed"] for d in draws] == [4, 5, 6]
    assert draws[0]["test_sections"] != draws[1]["test_sections"]  # the splits differ
    assert draws[1]["test_sections"] == draws[2]["test_sections"]  # ... but not always:
    assert summary["summary"]["distinct_splits"] == 2  # said, and warned about
    assert "warning: draws 2 and 3 (split seed 5 and split seed 6) have the same test sections" in (
        captured.err
    )
    for d in draws:  # every draw splits all the sections
        assert len(d["train_sections"] + d["test_sections"]) == 20
    means = [np.mean([r["relative_change"] for r in d["sets"]]) for d in draws]
    s = summary["summary"]
    assert s["draws"] == 3 and s["draw_mean_test_changes"] == pytest.approx(means, abs=0)
    assert s["mean_test_change"] == pytest.approx(np.mean(means), rel=1e-12)
    assert s["sd_test_change"] == pytest.approx(np.std(means, ddof=1), rel=1e-12)
    assert s["sd_test_change"] > 0
    assert s["improved_draws"] == sum(m < 0 for m in means)
    changes_a = [d["sets"][0]["relative_change"] for d in draws]
    assert s["sets"]["A"]["mean_test_change"] == pytest.approx(np.mean(changes_a), rel=1e-12)
    assert summary["sets"] == draws[0]["sets"]
    text = (out / "experiment.md").read_text()
    assert "## Draw 3 (split seed 6)" in text and "Over 3 draws of the split (de)" in text
    assert "| A |" in captured.out
    assert len(spies["run_experiment"].calls) == 3


def test_repeats_pool_a_given_split(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "o"
    assert experiment_cli.main(_args(prepared, out, repeats="2")) == 0
    draws = json.loads((out / "experiment.json").read_text())["repeats"]
    for d in draws:  # train/ and test/ pooled: all six sections in every draw
        assert sorted(d["train_sections"] + d["test_sections"]) == sorted(
            f"synthetic_11_{i:03d}" for i in range(6)
        )


def test_one_draw_has_a_summary_without_a_spread(prepared: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert experiment_cli.main(_args(prepared, out)) == 0
    summary = json.loads((out / "experiment.json").read_text())
    assert summary["repeats"][0]["split_seed"] is None  # the split given in --data
    assert summary["summary"]["draws"] == 1 and summary["summary"]["sd_test_change"] is None


@pytest.mark.slow
def test_a_sigkilled_experiment_resumes_to_the_uninterrupted_costs_set_by_set(
    prepared: Path, tmp_path: Path
) -> None:
    """Killed (SIGKILL) in the middle of the first set's tuning, after one finished set,
    and after three of four; each time --resume; the costs equal the uninterrupted run's
    bit for bit, set by set (times differ)."""
    import os
    import signal
    import subprocess
    import time

    from ament_index_python.packages import get_package_prefix
    from lat_tuner.search.checkpoint import read_checkpoint

    executable = Path(get_package_prefix("lat_tuner")) / "lib" / "lat_tuner" / "experiment"

    def command(out: Path, *extra: str) -> list[str]:
        options = {"sets": "A,B", "seed": "3", "maxiter": "8", "popsize": "2", "repeats": "2"}
        return [str(executable), *_args(prepared, out, **options), "--tol", "0", *extra]

    full = subprocess.run(command(tmp_path / "full"), capture_output=True, text=True)
    assert full.returncode == 0, full.stderr
    cut = tmp_path / "cut"
    state = cut / "experiment_state.json"
    first = cut / "checkpoints" / "draw_1" / "A_de.npz"

    def finished() -> int:
        try:
            return len(json.loads(state.read_text())["finished"])
        except (OSError, ValueError):
            return 0

    def mid_first_set() -> bool:
        try:
            return finished() == 0 and read_checkpoint(first).generation >= 2
        except Exception:  # not written yet
            return False

    moments = [mid_first_set, lambda: finished() >= 1, lambda: finished() >= 3]
    for i, moment in enumerate(moments):
        extra = ("--resume",) if i else ()
        process = subprocess.Popen(
            command(cut, *extra), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        deadline = time.monotonic() + 120
        while process.poll() is None and time.monotonic() < deadline:
            if moment():
                os.kill(process.pid, signal.SIGKILL)
                break
            time.sleep(0.002)
        assert process.wait(30) == -signal.SIGKILL, f"run {i + 1} ended before its kill"
        assert not (cut / "experiment.json").exists()
    assert finished() in (3, 4)  # the kill came after the third set (or the fourth)
    resumed = subprocess.run(command(cut, "--resume"), capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    expected = json.loads((tmp_path / "full" / "experiment.json").read_text())
    got = json.loads((cut / "experiment.json").read_text())
    assert len(_costs(got)) == 4 and _costs(got) == _costs(expected)
    assert got["summary"] == expected["summary"]


def test_a_salvaged_bag_is_warned_about_and_in_experiment_json(
    many_short: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from lat_sim.data.bag_writer import write_raw_bag
    from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive

    drive, _ = synthetic_drive(3, SyntheticDriveOptions(duration_s=30.0))
    bag = write_raw_bag(tmp_path / "cut", drive)
    (file,) = bag.glob("*.mcap")
    with file.open("r+b") as stream:
        stream.truncate(int(file.stat().st_size * 0.6))
    out = tmp_path / "o"
    argv = _args(many_short, out)
    argv.insert(argv.index("--data") + 2, str(bag))  # --data FOLDER BAG
    assert experiment_cli.main(argv) == 0
    err = capsys.readouterr().err
    assert f"lat_tuner experiment: warning: bag {bag} is truncated (salvaged): read " in err
    ((warning),) = json.loads((out / "experiment.json").read_text())["warnings"]
    assert warning["kind"] == "salvaged_bag" and "lost" in warning["message"]


@pytest.mark.slow
def test_datasets_make_each_dataset_and_split_it_with_every_split_seed(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from lat_sim.cli.make_dataset import dataset_drives

    out = tmp_path / "o"
    argv = _args(Path("unused"), out, repeats="2", dataset_seed="7", dataset_duration="25")
    argv[argv.index("--data") : argv.index("--data") + 2] = ["--datasets", "2"]
    assert experiment_cli.main(argv) == 0
    summary = json.loads((out / "experiment.json").read_text())
    draws = summary["repeats"]
    assert [(d["dataset_seed"], d["split_seed"]) for d in draws] == [(7, 0), (7, 1), (8, 0), (8, 1)]
    assert draws[0]["data"] == "make_dataset --seed 7 --duration 25"
    for d in draws:  # each dataset's own drives, every section in each of its draws
        drives = len(dataset_drives(d["dataset_seed"], 25.0))
        names = d["train_sections"] + d["test_sections"]
        assert {n[: len("drive_000")] for n in names} == {f"drive_{i:03d}" for i in range(drives)}
    assert summary["summary"]["draws"] == 4
    assert "## Draw 3 (dataset seed 8, split seed 0)" in (out / "experiment.md").read_text()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"datasets": "2"}, "give the data: --data DIR_OR_BAG ... or --datasets K"),
        ({"dataset_seed": "3"}, "--dataset-seed and --dataset-duration are for --datasets"),
        ({"datasets": "0"}, "argument --datasets: must be an integer >= 1, got 0"),
    ],
)
def test_datasets_options_are_checked(
    prepared: Path, tmp_path: Path, capsys: pytest.CaptureFixture, options: dict, message: str
) -> None:
    code, err = _one_line_exit(capsys, _args(prepared, tmp_path / "o", **options))
    assert code == 2 and message in err
