"""The options tune and experiment share: DCFP, mutation, settings from the options."""

import argparse
import re

import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_tuner.cli.arguments import (
    add_backend_arguments,
    add_search_arguments,
    dcfp_argument,
    mutation_argument,
    optimizers_argument,
    search_settings,
)
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search import CMAESSettings, DESettings


def test_dcfp_is_a_paper_set_or_five_weights() -> None:
    assert dcfp_argument(" b ") == paper_dcfp("B")
    assert dcfp_argument("1,2,3,4,5") == DesiredCostFunctionParameters(1, 2, 3, 4, 5)
    with pytest.raises(ValueError, match=re.escape("or 5 comma-separated weights, got '1,2'")):
        dcfp_argument("1,2")
    with pytest.raises(ValueError, match="--dcfp: "):
        dcfp_argument("1,2,x,4,5")


def test_mutation_is_a_weight_or_a_range() -> None:
    assert mutation_argument("0.7") == 0.7
    assert mutation_argument("0.2,1.1") == (0.2, 1.1)
    with pytest.raises(argparse.ArgumentTypeError, match="F or FMIN,FMAX"):
        mutation_argument("0.1,0.2,0.3")


def test_the_defaults_of_the_options_are_the_settings_defaults() -> None:
    parser = argparse.ArgumentParser()
    add_search_arguments(parser)
    add_backend_arguments(parser)
    args = parser.parse_args([])
    assert search_settings(args) == DESettings()
    assert (args.backend, args.scheduler, args.workers) == ("inprocess", None, None)


def test_optimizers_are_one_or_both_names() -> None:
    assert optimizers_argument("de") == ["de"]
    assert optimizers_argument(" CMAES,de") == ["cmaes", "de"]
    with pytest.raises(argparse.ArgumentTypeError, match="'ga' is not an optimizer"):
        optimizers_argument("de,ga")


def test_the_cmaes_defaults_of_the_options_are_its_settings_defaults() -> None:
    parser = argparse.ArgumentParser()
    add_search_arguments(parser)
    assert search_settings(parser.parse_args(["--optimizer", "cmaes"])) == CMAESSettings()
    several = argparse.ArgumentParser()
    add_search_arguments(several, several=True)
    args = several.parse_args(["--optimizer", "de,cmaes"])
    assert search_settings(args, "de") == DESettings()
    assert search_settings(args, "cmaes") == CMAESSettings()
