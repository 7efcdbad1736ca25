"""Golden planner trajectories of the sample bags (bag-based regression, like process replay).

For each sample bag ``bags/<name>/`` the stored planner parameters are the
ROS parameter file ``bags/goldens/<name>.yaml`` and the golden answers are
``bags/goldens/<name>.npz``: the planner's outputs on the bag's *raw* topics
(``lat_sim play``, open loop) over its first :data:`GOLDEN_STEPS` steps:
``stamps`` (K,) the odometry stamps (ns) of the steps that got a plan and
``trajectories`` (K, N+1, 3) the ``~/trajectory`` answered at each (kappa,
kappa_dot, kappa_ddot at tau = 0..N; kappa_ddot is NaN at tau = N).

Regenerate on purpose (after a deliberate change of planner or data)::

    python -m lat_sim.regression.goldens --regenerate  # workspace root, after colcon build

It starts the installed ``planner`` with each bag's parameter file on a
domain of its own and plays the bag through it. Without ``--regenerate`` it
checks the committed goldens and exits non-zero on a difference.
"""

from __future__ import annotations

import argparse
import os
import random
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

if TYPE_CHECKING:  # the node is built by the caller (rclpy is imported late)
    from lat_sim.ros.play import PlayNode

GOLDEN_BAGS = ("synthetic_highway", "udacity_hmb1", "comma2k19_example1")
GOLDEN_STEPS = 150
# The goldens are plans of the planner node, so they are held to the contract
# on plans (design section 5: the node's plan equals the core's to 1e-9):
# another LAPACK or OSQP build rounds the solves differently, and 1e-9 of the
# arrays' scale is what any correct planner must still meet. Measured: bit-exact
# on the machine that made them (the play is deterministic).
GOLDEN_RTOL = 1e-9
GOLDEN_ARRAYS = ("stamps", "trajectories")


def goldens_dir(bags_dir: Path) -> Path:
    return bags_dir / "goldens"


def stored_parameters(bags_dir: Path, bag: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``bags/goldens/<bag>.yaml``."""
    text = (goldens_dir(bags_dir) / f"{bag}.yaml").read_text()
    return dict(yaml.safe_load(text)["/**"]["ros__parameters"])


def play_golden(node: PlayNode, bags_dir: Path, bag: str) -> dict[str, np.ndarray]:
    """Play the first GOLDEN_STEPS steps of ``bag`` through the planner ``node`` (a
    :class:`~lat_sim.ros.play.PlayNode`) talks to; the arrays of a golden."""
    stored = stored_parameters(bags_dir, bag)
    result = node.play(
        bags_dir / bag,
        int(stored["horizon_steps"]),
        float(stored["sample_time"]),
        max_steps=GOLDEN_STEPS,
    )
    stamps = np.array(sorted(result.trajectories), dtype=np.int64)
    n = int(stored["horizon_steps"])
    trajectories = np.array([result.trajectories[s] for s in stamps]).reshape(-1, n + 1, 3)
    return {"stamps": stamps, "trajectories": trajectories}


def compare(golden: dict[str, np.ndarray], got: dict[str, np.ndarray]) -> tuple[bool, float]:
    """(bit-exact?, largest difference relative to each column's scale); the stamps must
    be the same steps exactly."""
    exact, worst = True, 0.0
    if not np.array_equal(np.asarray(golden["stamps"]), np.asarray(got["stamps"])):
        return False, float("inf")
    a, b = np.asarray(golden["trajectories"]), np.asarray(got["trajectories"])
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return False, float("inf")
    exact = bool(np.array_equal(a, b, equal_nan=True))
    scale = np.nanmax(np.abs(a), axis=(0, 1))
    worst = float(np.nanmax(np.abs(a - b) / np.where(scale > 0, scale, 1.0)))
    return exact, worst


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m lat_sim.regression.goldens", description=__doc__
    )
    parser.add_argument("--regenerate", action="store_true", help="overwrite bags/goldens/*.npz")
    parser.add_argument("--bags-dir", type=Path, default=Path("bags"))
    args = parser.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from lat_planner.ros.launch import start_planner

    from lat_sim.ros import sim_node
    from lat_sim.ros.play import PlayNode

    failures = 0
    for bag in GOLDEN_BAGS:
        params = goldens_dir(args.bags_dir) / f"{bag}.yaml"
        domain = random.randint(101, 200)
        planner = start_planner(params, domain_id=domain)
        context = sim_node.init_context(domain_id=domain)
        try:
            node = PlayNode(context=context)
            node.wait_for_planner(30.0)
            got = play_golden(node, args.bags_dir, bag)
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
            planner.close()
        out = goldens_dir(args.bags_dir) / f"{bag}.npz"
        if args.regenerate:
            np.savez_compressed(out, allow_pickle=True, **got)  # the default, named for mypy
            print(f"{out}: {got['stamps'].shape[0]} planned steps")
        else:
            with np.load(out) as data:
                exact, worst = compare(dict(data), got)
            ok = worst <= GOLDEN_RTOL
            failures += not ok
            what = "bit-exact" if exact else f"max rel diff {worst:.3g}"
            print(f"{bag}: {what} {'ok' if ok else 'FAIL'}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
