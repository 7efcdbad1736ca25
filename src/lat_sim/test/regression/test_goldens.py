"""Goldens of the sample bags (lat_sim.regression.goldens): the replay of each
bag through the installed planner reproduces its stored trajectories to the
contract on plans (design section 5, 1e-9); the comparison itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lat_planner.planner_parameters import PlannerParameters
from lat_sim.regression import goldens

BAGS = Path(__file__).resolve().parents[4] / "bags"


def arrays(scale: float = 1.0) -> dict[str, np.ndarray]:
    trajectories = np.arange(1.0, 25.0).reshape(2, 4, 3) * scale
    trajectories[:, -1, 2] = np.nan  # the last point has a state but no input
    return {"stamps": np.array([10, 20], dtype=np.int64), "trajectories": trajectories}


def test_identical_arrays_are_bit_exact() -> None:
    assert goldens.compare(arrays(), arrays()) == (True, 0.0)


def test_difference_is_relative_to_each_columns_scale() -> None:
    got = arrays()
    got["trajectories"][1, 0, 0] += 22.0 * 1e-10  # column 0 spans up to 22
    exact, worst = goldens.compare(arrays(), got)
    assert not exact
    assert worst == pytest.approx(1e-10, rel=1e-3)
    assert worst <= goldens.GOLDEN_RTOL


def test_other_steps_shape_or_nan_pattern_is_infinitely_different() -> None:
    other = arrays()
    other["stamps"] = np.array([10, 30])
    assert goldens.compare(arrays(), other) == (False, np.inf)
    shorter = {"stamps": arrays()["stamps"], "trajectories": arrays()["trajectories"][:1]}
    assert goldens.compare(arrays(), shorter) == (False, np.inf)
    filled = arrays()
    filled["trajectories"][0, -1, 2] = 0.0
    assert goldens.compare(arrays(), filled) == (False, np.inf)


@pytest.mark.parametrize("bag", goldens.GOLDEN_BAGS)
def test_stored_parameters_are_valid_planner_parameters(bag: str) -> None:
    stored = goldens.stored_parameters(BAGS, bag)
    # Stored before speed schedules: a params file without them stays valid, as it was.
    got = PlannerParameters(**stored).as_dict()
    assert {name: got[name] for name in stored} == stored
    with np.load(goldens.goldens_dir(BAGS) / f"{bag}.npz") as data:
        # Every one of the GOLDEN_STEPS raw steps of the sample bags gets a plan.
        assert data["stamps"].shape == (goldens.GOLDEN_STEPS,)
        assert data["trajectories"].shape == (goldens.GOLDEN_STEPS, 31, 3)


@pytest.fixture(scope="module")
def player(session_domain_id: int):
    """A planner for open-loop plays (no accel: it must not wait for one) and its player."""
    import rclpy
    from lat_planner.ros.launch import start_planner
    from lat_sim.ros import sim_node
    from lat_sim.ros.play import PlayNode

    process = start_planner(namespace="/goldens", domain_id=session_domain_id)
    context = sim_node.init_context()
    node = PlayNode(context=context, namespace="/goldens")
    try:
        node.wait_for_planner(30.0)
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        process.close()


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("bag", goldens.GOLDEN_BAGS)
def test_bag_reproduces_its_golden_trajectories(player: object, bag: str) -> None:
    assert player.set_planner_parameters(goldens.stored_parameters(BAGS, bag)).successful
    got = goldens.play_golden(player, BAGS, bag)
    with np.load(goldens.goldens_dir(BAGS) / f"{bag}.npz") as data:
        exact, worst = goldens.compare(dict(data), got)
    # GOLDEN_RTOL is the contract on plans (1e-9); bit-exact on the machine
    # that made the goldens.
    assert worst <= goldens.GOLDEN_RTOL, (
        f"{bag}: max relative difference {worst:.3g} (bit-exact: {exact})"
    )
