import re

import numpy as np
import pytest
from lat_tuner.backends.base import InProcessBackend
from lat_tuner.backends.dask_cluster import DaskBackend, shard_sections
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search.problem import cfp_rows


def test_shards_are_contiguous_and_balanced(small_data: tuple) -> None:
    train, test = small_data
    sections = train + test
    shards = shard_sections(sections, 2)
    assert [s.name for shard in shards for s in shard] == [s.name for s in sections]
    steps = [sum(s.steps for s in shard) for shard in shards]
    assert max(steps) < 0.75 * sum(steps)


@pytest.mark.slow
def test_local_cluster_of_two_workers_equals_in_process(small_data: tuple) -> None:
    train, test = small_data
    sections = train + test
    dcfp = paper_dcfp("F")
    rng = np.random.default_rng(0)
    population = np.column_stack([rng.uniform(-3, 6, (12, 4)), rng.uniform(0.5, 1, 12)])
    expected = InProcessBackend(sections, dcfp).costs(cfp_rows(population))
    backend = DaskBackend(sections, dcfp, workers=2)
    try:
        assert len(backend.addresses) == 2
        got = backend.costs(cfp_rows(population))
        again = backend.costs(cfp_rows(population))
    finally:
        backend.close()
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(again, got)


@pytest.mark.slow
def test_unreachable_scheduler_is_a_clear_error(small_data: tuple) -> None:
    from lat_tuner.errors import TunerError

    with pytest.raises(
        TunerError, match=re.escape("cannot reach the Dask scheduler tcp://127.0.0.1:9")
    ):
        DaskBackend(
            small_data[0], paper_dcfp("A"), scheduler="tcp://127.0.0.1:9", connect_timeout_s=2.0
        )


@pytest.mark.slow
def test_dask_gives_the_in_process_figures_and_settled_j(small_data: tuple) -> None:
    train, test = small_data
    sections = train + test
    dcfp = paper_dcfp("F")
    rng = np.random.default_rng(1)
    population = np.column_stack([rng.uniform(-3, 6, (5, 4)), rng.uniform(0.5, 1, 5)])
    expected = InProcessBackend(sections, dcfp, 1.0).costs_and_figures(cfp_rows(population))
    backend = DaskBackend(sections, dcfp, workers=2, settle_s=1.0)
    try:
        got = backend.costs_and_figures(cfp_rows(population))
        costs = backend.costs(cfp_rows(population))
    finally:
        backend.close()
    np.testing.assert_array_equal(got[0], expected[0])
    np.testing.assert_array_equal(costs, expected[0])
    np.testing.assert_allclose(got[1], expected[1], rtol=1e-12)
