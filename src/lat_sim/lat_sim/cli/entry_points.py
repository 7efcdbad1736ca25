"""lat_sim's console scripts. Each imports its command's module only through
:func:`lat_planner.process_signals.launch`, so a signal during the imports is one line
(exit 130 or 143), as it is later."""

from __future__ import annotations

from lat_planner.process_signals import launch


def lat_sim() -> int:
    return launch("lat_sim.cli.main:main", "lat_sim", executable=True)


def evaluate() -> int:
    return launch("lat_sim.cli.evaluate:main", "lat_sim evaluate", executable=True)


def make_bag() -> int:
    return launch("lat_sim.cli.make_bag:main", "lat_sim make_bag", executable=True)


def make_dataset() -> int:
    return launch("lat_sim.cli.make_dataset:main", "lat_sim make_dataset", executable=True)


def play() -> int:
    return launch("lat_sim.cli.play:main", "lat_sim play", executable=True)


def prepare() -> int:
    return launch("lat_sim.cli.prepare:main", "lat_sim prepare", executable=True)


def replay() -> int:
    return launch("lat_sim.cli.replay:main", "lat_sim replay", executable=True)


def sim() -> int:
    return launch("lat_sim.cli.replay:sim_main", "lat_sim sim", executable=True)


def synthesize() -> int:
    return launch("lat_sim.cli.synthesize:main", "lat_sim synthesize", executable=True)
