"""backends.base: the evaluators of a population, and make_backend's options."""

import re

import numpy as np
import pytest
from lat_tuner.backends.base import (
    BACKENDS,
    InProcessBackend,
    ReferenceBackend,
    backend_name,
    check_backend_options,
    make_backend,
)
from lat_tuner.errors import BackendError, TunerError
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search.problem import cfp_rows

Calls = dict[str, list[dict[str, object]]]


def test_in_process_equals_the_reference_evaluator_to_1e_6(small_data: tuple) -> None:
    """design section 5: fast == reference (OSQP at every step) to 1e-6 relative."""
    train, _ = small_data
    dcfp = paper_dcfp("B")
    rows = cfp_rows(np.array([[1.0, 0.5, 2.0, 1.0, 1.0], [-1.0, 3.0, 0.0, 4.0, 0.8]]))
    fast = InProcessBackend(train, dcfp).costs(rows)
    reference = ReferenceBackend(train, dcfp).costs(rows)
    assert fast.shape == (2,) and np.all(fast > 0)
    np.testing.assert_allclose(fast, reference, rtol=1e-6)


def test_a_candidate_costs_the_sum_over_sections(small_data: tuple) -> None:
    """Paper eq. 10: the objective is the sum of J over all training sections."""
    train, _ = small_data
    dcfp = paper_dcfp("E")
    rows = cfp_rows(np.array([[0.5, 2.0, 1.0, 3.0, 0.9]]))
    whole = InProcessBackend(train, dcfp).costs(rows)
    parts = sum(InProcessBackend([s], dcfp).costs(rows) for s in train)
    np.testing.assert_allclose(whole, parts, rtol=1e-12)
    backend = InProcessBackend(train, dcfp)
    assert backend.steps_per_candidate == sum(s.steps - 1 for s in train)


def test_make_backend_passes_scheduler_to_the_dask_backend(
    small_data: tuple, backend_calls: Calls
) -> None:
    backend = make_backend("dask", small_data[0], paper_dcfp("A"), scheduler="tcp://10.1.2.3:8786")
    assert backend_calls["dask"] == [
        {"args": (), "scheduler": "tcp://10.1.2.3:8786", "workers": None, "settle_s": 0.0}
    ]
    assert backend_name(backend) == "dask"


def test_make_backend_passes_workers_to_the_dask_backend(
    small_data: tuple, backend_calls: Calls
) -> None:
    make_backend("dask", small_data[0], paper_dcfp("A"), workers=3)
    assert backend_calls["dask"] == [{"args": (), "scheduler": None, "workers": 3, "settle_s": 0.0}]


def test_make_backend_passes_workers_to_the_ros_backend(
    small_data: tuple, backend_calls: Calls
) -> None:
    backend = make_backend("ros", small_data[0], paper_dcfp("A"), workers=2)
    make_backend("ros", small_data[0], paper_dcfp("A"))
    assert backend_calls["ros"] == [
        {"args": (), "workers": 2, "settle_s": 0.0},
        {"args": (), "workers": 1, "settle_s": 0.0},
    ]
    assert backend_name(backend) == "ros"


def test_backend_names() -> None:
    assert BACKENDS == ("inprocess", "reference", "dask", "ros")
    assert backend_name(ReferenceBackend([], paper_dcfp("A"))) == "reference"
    assert backend_name(object()) == "object"


@pytest.mark.parametrize(
    ("name", "scheduler", "workers", "message"),
    [
        ("gpu", None, None, "unknown backend 'gpu'; choose one of inprocess, reference, dask, ros"),
        ("inprocess", "tcp://h:1", None, "--scheduler is for the dask backend, not inprocess"),
        ("ros", "tcp://h:1", None, "--scheduler is for the dask backend, not ros"),
        ("reference", None, 2, "--workers is for the dask and ros backends, not reference"),
        ("dask", None, 0, "--workers must be an integer >= 1, got 0"),
        ("ros", None, -2, "--workers must be an integer >= 1, got -2"),
        ("dask", "tcp://h:1", 2, "with --scheduler the cluster's own workers are used"),
    ],
)
def test_options_a_backend_would_not_use_are_refused(
    name: str, scheduler: str | None, workers: int | None, message: str, small_data: tuple
) -> None:
    with pytest.raises(BackendError, match=re.escape(message)):
        check_backend_options(name, scheduler, workers)
    with pytest.raises(TunerError, match=re.escape(message)):
        make_backend(name, small_data[0], paper_dcfp("A"), scheduler=scheduler, workers=workers)


def test_a_backend_needs_sections() -> None:
    with pytest.raises(BackendError, match="at least one training section"):
        make_backend("inprocess", [], paper_dcfp("A"))


def test_settle_and_figures_agree_between_in_process_and_reference(small_data: tuple) -> None:
    """--settle leaves the same rows out of J in both; --limit's figures agree to 1e-6."""
    train, _ = small_data
    dcfp = paper_dcfp("B")
    rows = cfp_rows(np.array([[1.0, 0.5, 2.0, 1.0, 1.0], [-1.0, 3.0, 0.0, 4.0, 0.8]]))
    fast, fast_figures = InProcessBackend(train[:2], dcfp, 1.5).costs_and_figures(rows)
    reference = ReferenceBackend(train[:2], dcfp, 1.5)
    slow, slow_figures = reference.costs_and_figures(rows)
    np.testing.assert_allclose(fast, slow, rtol=1e-6)
    np.testing.assert_allclose(fast_figures, slow_figures, rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(reference.costs(rows), slow)
    assert np.all(fast < InProcessBackend(train[:2], dcfp).costs(rows))  # rows left out
    np.testing.assert_array_equal(InProcessBackend(train[:2], dcfp, 1.5).costs(rows), fast)


def test_settle_reaches_the_dask_and_ros_backends(small_data: tuple, backend_calls: Calls) -> None:
    make_backend("dask", small_data[0], paper_dcfp("A"), workers=2, settle_s=1.5)
    make_backend("ros", small_data[0], paper_dcfp("A"), settle_s=0.5)
    assert backend_calls["dask"][0]["settle_s"] == 1.5
    assert backend_calls["ros"][0]["settle_s"] == 0.5


def test_the_ros_backend_refuses_limits_in_one_line(
    small_data: tuple, backend_calls: Calls
) -> None:
    with pytest.raises(BackendError, match="the ros backend does not give the driving-dynamics"):
        make_backend("ros", small_data[0], paper_dcfp("A"), figures=True)
    assert not backend_calls["ros"]


def test_a_settle_time_that_leaves_no_row_is_refused(small_data: tuple) -> None:
    name = small_data[0][0].name
    with pytest.raises(BackendError, match=f"--settle 60 s leaves no row of section '{name}'"):
        make_backend("inprocess", small_data[0], paper_dcfp("A"), settle_s=60.0)
