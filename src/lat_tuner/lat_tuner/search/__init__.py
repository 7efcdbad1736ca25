"""The search: differential evolution or CMA-ES over the tuning problem's box, with exact resume.

- ``problem``: the paper's problem (eq. 10) as a box in five search variables;
- ``settings``: the DE and CMA-ES settings, validated when made;
- ``de``: DE stepped one generation at a time, checkpointed after each;
- ``cma_es``: CMA-ES stepped one generation at a time, checkpointed after each;
- ``generations``: the generation loop both share (record, checkpoint, callback, stop);
- ``scipy_de_state``: the one module that touches scipy's private solver;
- ``cmaes_state``: the one module that touches the state of ``cmaes.CMA``;
- ``optimizers``: the registry of the ``--optimizer`` choice (name -> settings, run, resume check);
- ``checkpoint``: ``checkpoint.npz``, written atomically, checked on reading.

``lat_tuner.tune`` runs either with a backend from ``lat_tuner.backends``.
"""

from lat_tuner.search.checkpoint import Generation
from lat_tuner.search.cma_es import check_resume_cmaes, run_cmaes
from lat_tuner.search.de import DEOutcome, check_resume, run_de
from lat_tuner.search.outcome import SearchOutcome
from lat_tuner.search.settings import (
    INITS,
    OPTIMIZER_NAMES,
    STRATEGIES,
    CMAESSettings,
    DESettings,
    SearchSettings,
)

__all__ = [
    "INITS",
    "OPTIMIZER_NAMES",
    "STRATEGIES",
    "CMAESSettings",
    "DEOutcome",
    "DESettings",
    "Generation",
    "SearchOutcome",
    "SearchSettings",
    "check_resume",
    "check_resume_cmaes",
    "run_cmaes",
    "run_de",
]
