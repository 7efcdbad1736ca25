"""The contract check of ``tune --validate-ros`` (lat_tuner.validation): a node's J that
differs from the offline J by more than 1e-3 is an error naming both (the real node run
is in test/test_ros_pairs.py)."""

from __future__ import annotations

import numpy as np
import pytest
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.data.synthetic import random_sections
from lat_tuner.paper_sets import paper_dcfp

from lat_tuner import validation


class FakeBackend:
    """A planner node whose J is the offline J times ``factor``."""

    factor = 1.0

    def __init__(self, sections: list, dcfp: object, workers: int, timeout_s: float) -> None:
        self.sections, self.dcfp = sections, dcfp
        self.node_names = ["/lat_tuning_1_0_w0/lat_planner"]
        self.closed = False

    def costs(self, rows: np.ndarray) -> np.ndarray:
        from lat_planner.weights import CostFunctionParameters

        cfp = CostFunctionParameters(*rows[0])
        return np.array([evaluate_reference(self.sections, cfp, self.dcfp).total_cost]) * (
            self.factor
        )

    def close(self) -> None:
        self.closed = True


@pytest.fixture
def fake_node(monkeypatch: pytest.MonkeyPatch) -> type[FakeBackend]:
    import lat_tuner.backends.ros_pairs as ros_pairs

    monkeypatch.setattr(ros_pairs, "RosBackend", FakeBackend)
    return FakeBackend


@pytest.mark.parametrize(("factor", "ok"), [(1.0, True), (1 + 5e-4, True), (1 + 2e-3, False)])
def test_the_node_must_agree_with_the_offline_cost(
    fake_node: type[FakeBackend], factor: float, ok: bool
) -> None:
    fake_node.factor = factor
    sections = random_sections(3, 1, duration_s=(6.0, 6.0))
    dcfp = paper_dcfp("A")
    cfp = dcfp.as_planner_parameters()
    if ok:
        result = validation.validate_over_ros(sections, cfp, dcfp)
        assert result.relative_difference == pytest.approx(factor - 1, abs=1e-12)
        assert result.as_json()["contract_rtol"] == 1e-3
    else:
        with pytest.raises(validation.RosValidationError, match="were the parameters applied"):
            validation.validate_over_ros(sections, cfp, dcfp)
