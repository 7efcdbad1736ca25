"""The optimizer registry (lat_tuner.search.optimizers): names, settings from options,
the resume check and the CLI's choices all come from it."""

from __future__ import annotations

import argparse

import pytest
from lat_tuner.cli.arguments import add_search_arguments, search_settings
from lat_tuner.errors import TunerError
from lat_tuner.search.optimizers import DEFAULT_OPTIMIZER, OPTIMIZERS, optimizer_of
from lat_tuner.search.settings import OPTIMIZER_NAMES, CMAESSettings, DESettings


def test_the_registry_holds_both_searches_under_their_settings_names() -> None:
    assert tuple(OPTIMIZERS) == OPTIMIZER_NAMES == (DESettings.optimizer, CMAESSettings.optimizer)
    assert DEFAULT_OPTIMIZER == DESettings.optimizer
    for entry in OPTIMIZERS.values():
        assert entry.label and entry.full_name and entry.settings_type.method
    owned = [set(o.own_options) for o in OPTIMIZERS.values()]
    assert not set.intersection(*owned)


@pytest.mark.parametrize("name", tuple(OPTIMIZERS))
def test_settings_from_options_are_of_the_entry_and_carry_the_values(name: str) -> None:
    entry = OPTIMIZERS[name]
    settings = entry.settings_from_options({"seed": 7, "maxiter": 3, "tol": 0.5, "atol": 0.0})
    assert isinstance(settings, entry.settings_type)
    assert (settings.seed, settings.maxiter, settings.tol) == (7, 3, 0.5)
    assert optimizer_of(settings) is entry


def test_a_value_of_no_search_is_refused() -> None:
    with pytest.raises(TunerError, match="must be a DESettings or CMAESSettings"):
        optimizer_of({"seed": 1})  # type: ignore[arg-type]  # a wrong type on purpose


@pytest.mark.parametrize("name", tuple(OPTIMIZERS))
def test_the_cli_offers_every_registered_optimizer(name: str) -> None:
    parser = argparse.ArgumentParser()
    add_search_arguments(parser)
    args = parser.parse_args(["--optimizer", name, "--seed", "3"])
    settings = search_settings(args)
    assert isinstance(settings, OPTIMIZERS[name].settings_type)
    assert settings.seed == 3
