"""DESettings and CMAESSettings: frozen, validated when made, messages with the valid range."""

import dataclasses
import re

import pytest
from lat_tuner.errors import SettingsError, TunerError
from lat_tuner.search import INITS, STRATEGIES, CMAESSettings, DESettings


def test_defaults_are_scipys() -> None:
    s = DESettings()
    assert (s.popsize, s.maxiter, s.tol, s.atol, s.strategy) == (15, 100, 0.01, 0.0, "best1bin")
    assert (s.mutation, s.recombination, s.init, s.seed) == ((0.5, 1.0), 0.7, "latinhypercube", 0)


def test_settings_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        DESettings().popsize = 3  # type: ignore[misc]  # frozen on purpose: the test


def test_a_mutation_range_is_kept_as_a_tuple_of_floats() -> None:
    assert DESettings(mutation=[0.2, 1]).mutation == (0.2, 1.0)
    assert DESettings(mutation=0.8).mutation == 0.8
    assert type(DESettings(mutation=1).mutation) is float


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("seed", -1, "seed must be an integer >= 0, got -1"),
        ("seed", 1.5, "seed must be an integer >= 0, got 1.5"),
        ("popsize", 0, "popsize must be an integer >= 1, got 0"),
        ("popsize", True, "popsize must be an integer >= 1, got True"),
        ("maxiter", 0, "maxiter must be an integer >= 1, got 0"),
        ("tol", -0.1, "tol must be a finite number >= 0, got -0.1"),
        ("tol", float("nan"), "tol must be a finite number >= 0, got nan"),
        ("atol", float("inf"), "atol must be a finite number >= 0, got inf"),
        ("strategy", "best3bin", "strategy 'best3bin' is not one of best1bin, best1exp"),
        ("mutation", 2.0, "mutation must be a number in [0, 2) or a pair (min, max) in [0, 2)"),
        ("mutation", (0.5, 2.5), "mutation must be a number in [0, 2) or a pair"),
        ("mutation", (0.1, 0.2, 0.3), "mutation must be a number in [0, 2) or a pair"),
        ("mutation", (1.0, 0.5), "mutation (min, max) needs min <= max, got (1.0, 0.5)"),
        ("recombination", 1.5, "recombination must be a number in [0, 1], got 1.5"),
        ("init", "grid", "init 'grid' is not one of latinhypercube, random, sobol, halton"),
    ],
)
def test_a_bad_setting_is_refused_with_its_valid_range(
    field: str, value: object, message: str
) -> None:
    with pytest.raises(SettingsError, match=re.escape(message)):
        DESettings(**{field: value})
    assert issubclass(SettingsError, TunerError)


def test_every_strategy_and_init_is_accepted() -> None:
    for strategy in STRATEGIES:
        assert DESettings(strategy=strategy).strategy == strategy
    for init in INITS:
        assert DESettings(init=init).init == init


def test_each_settings_type_names_its_optimizer_outside_its_fields() -> None:
    assert (DESettings.optimizer, CMAESSettings.optimizer) == ("de", "cmaes")
    assert "optimizer" not in dataclasses.asdict(CMAESSettings())  # not in the identity
    s = CMAESSettings()
    assert (s.seed, s.popsize, s.maxiter, s.tol, s.atol, s.sigma0) == (0, None, 100, 0.01, 0.0, 0.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.sigma0 = 0.3  # type: ignore[misc]  # frozen on purpose: the test


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("seed", -1, "seed must be an integer >= 0, got -1"),
        ("seed", 2**32, "seed must be < 2**32 for CMA-ES (numpy RandomState), got 4294967296"),
        ("popsize", 0, "popsize must be an integer >= 1, got 0"),
        ("popsize", 2.0, "popsize must be an integer >= 1, got 2.0"),
        ("maxiter", 0, "maxiter must be an integer >= 1, got 0"),
        ("tol", -1.0, "tol must be a finite number >= 0, got -1.0"),
        ("sigma0", 0.0, "sigma0 must be a number in (0, 1], got 0.0"),
        ("sigma0", 1.5, "sigma0 must be a number in (0, 1], got 1.5"),
        ("sigma0", float("nan"), "sigma0 must be a number in (0, 1], got nan"),
    ],
)
def test_a_bad_cmaes_setting_is_refused_with_its_valid_range(
    field: str, value: object, message: str
) -> None:
    with pytest.raises(SettingsError, match=re.escape(message)):
        CMAESSettings(**{field: value})
