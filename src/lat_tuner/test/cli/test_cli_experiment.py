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
