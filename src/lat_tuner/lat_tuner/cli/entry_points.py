"""lat_tuner's console scripts. Each imports its command's module only through
:func:`lat_planner.process_signals.launch`, so a signal during the imports is one line
(exit 130 or 143), as it is later."""

from __future__ import annotations

from lat_planner.process_signals import launch


def tune() -> int:
    return launch("lat_tuner.cli.tune:main", "lat_tuner tune", executable=True)


def experiment() -> int:
    return launch("lat_tuner.cli.experiment:main", "lat_tuner experiment", executable=True)


def neutral() -> int:
    return launch("lat_tuner.cli.neutral:main", "lat_tuner neutral", executable=True)


def bench() -> int:
    return launch("lat_tuner.bench.tuning:main", "lat_tuner bench", executable=True)
