"""lat_sim's console scripts. Each imports its command's module only through
:func:`lat_planner.process_signals.launch`, so a signal during the imports is one line
(exit 130 or 143), as it is later."""

from __future__ import annotations

from lat_planner.process_signals import launch


def lat_sim() -> int:
    return launch("lat_sim.cli.main:main", "lat_sim")


def evaluate() -> int:
    return launch("lat_sim.cli.evaluate:main", "lat_sim evaluate")


def make_bag() -> int:
    return launch("lat_sim.cli.make_bag:main", "lat_sim make_bag")


def make_dataset() -> int:
    return launch("lat_sim.cli.make_dataset:main", "lat_sim make_dataset")


def play() -> int:
    return launch("lat_sim.cli.play:main", "lat_sim play")


def prepare() -> int:
    return launch("lat_sim.cli.prepare:main", "lat_sim prepare")


def replay() -> int:
    return launch("lat_sim.cli.replay:main", "lat_sim replay")


def sim() -> int:
    return launch("lat_sim.cli.replay:sim_main", "lat_sim sim")


def synthesize() -> int:
    return launch("lat_sim.cli.synthesize:main", "lat_sim synthesize")
