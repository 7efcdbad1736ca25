"""The optimizers by name: the one registry of the ``--optimizer`` choice.

Each entry joins what the rest of the tuner needs of a search: its settings type
(which carries the name, label and method text, :mod:`lat_tuner.search.settings`), its
run and resume check, the command-line options only it has, and how those options
become its settings. ``tune``, the CLI's ``--optimizer`` choices, the progress label,
the report's method and the checkpoint's name check all read it.

To add an optimizer: its settings class (in ``settings.py``, with ``optimizer``,
``label``, ``full_name``, ``method``), its module with ``run_*`` and ``check_resume_*``
(a :class:`~lat_tuner.search.generations.GenerationSearch`), an entry here, and its
tests.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from lat_tuner.errors import TunerError
from lat_tuner.search.cma_es import check_resume_cmaes, run_cmaes
from lat_tuner.search.de import check_resume, run_de
from lat_tuner.search.generations import Objective, OnGeneration
from lat_tuner.search.outcome import SearchOutcome
from lat_tuner.search.settings import CMAESSettings, DESettings, SearchSettings


class RunSearch(Protocol):
    def __call__(
        self,
        objective: Objective,
        bounds: Sequence[tuple[float, float]],
        x0: NDArray[np.float64],
        settings: Any,
        *,
        on_generation: OnGeneration | None = None,
        checkpoint: Path | None = None,
        resume: bool = False,
        identity: dict[str, Any] | None = None,
    ) -> SearchOutcome: ...


CheckResume = Callable[
    [Path, Sequence[tuple[float, float]], NDArray[np.float64], Any, dict[str, Any]], None
]
SettingsFromOptions = Callable[[Mapping[str, Any]], SearchSettings]


@dataclass(frozen=True)
class Optimizer:
    """A search the tuner can run."""

    settings_type: type[DESettings] | type[CMAESSettings]
    run: RunSearch
    check_resume: CheckResume
    own_options: tuple[str, ...]  # command-line options (dest names) only this search has
    settings_from_options: SettingsFromOptions  # option values (None: not given) -> settings

    @property
    def name(self) -> str:
        return self.settings_type.optimizer

    @property
    def label(self) -> str:
        return self.settings_type.label

    @property
    def full_name(self) -> str:
        return self.settings_type.full_name


def _given(options: Mapping[str, Any], defaults: object, name: str) -> Any:
    value = options.get(name)
    return getattr(defaults, name) if value is None else value


def _de_settings(options: Mapping[str, Any]) -> SearchSettings:
    defaults = DESettings()
    names = ("seed", "popsize", "maxiter", "tol", "atol", "strategy", "mutation")
    values = {n: _given(options, defaults, n) for n in (*names, "recombination", "init")}
    return DESettings(**values)


def _cmaes_settings(options: Mapping[str, Any]) -> SearchSettings:
    defaults = CMAESSettings()
    names = ("seed", "maxiter", "tol", "atol", "sigma0")
    values = {n: _given(options, defaults, n) for n in names}
    # popsize None is CMA-ES's own default (cmaes's 4 + 3 ln 5), not DE's 15.
    return CMAESSettings(popsize=options.get("popsize"), **values)


OPTIMIZERS: dict[str, Optimizer] = {
    o.name: o
    for o in (
        Optimizer(
            DESettings,
            run_de,
            check_resume,
            ("strategy", "mutation", "recombination", "init"),
            _de_settings,
        ),
        Optimizer(CMAESSettings, run_cmaes, check_resume_cmaes, ("sigma0",), _cmaes_settings),
    )
}
DEFAULT_OPTIMIZER = DESettings.optimizer


def optimizer_of(settings: SearchSettings) -> Optimizer:
    """The registry entry of a settings value (its type names the search)."""
    entry = OPTIMIZERS.get(getattr(settings, "optimizer", ""))
    if entry is None or not isinstance(settings, entry.settings_type):
        types = " or ".join(o.settings_type.__name__ for o in OPTIMIZERS.values())
        raise TunerError(f"settings must be a {types}, got {type(settings).__name__}")
    return entry
