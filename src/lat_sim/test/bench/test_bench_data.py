"""The benchmarks' frozen data (lat_sim.bench.bench_data): the same sections on every
commit, and the pieces of a streamed data set are the whole set's sections."""

import numpy as np
import pytest
from lat_sim.bench import bench_data

# Fingerprints of the bench data as BENCHMARKS.md's figures were measured on it. A
# change of the synthetic generator (roads, speeds, lane model, seeding) that moves
# these moves every figure: keep the bench data as it is (copy the generator into
# bench_data) or remeasure the baselines and record new fingerprints here.
PAPER_1X = (20, 7986, 396560.6987306494, 506.03891068460996, 4674534.0353031745)
EVALUATOR_BOUNDED = (15, 2907, 141217.44008626192, 202.59822366033976, 1816753.0155410683)


def fingerprint(sections: list) -> tuple:
    return (
        len(sections),
        sum(s.steps for s in sections),
        float(sum(np.abs(s.ref_plan).sum() for s in sections)),
        float(sum(np.abs(s.delta_d).sum() for s in sections)),
        float(sum(s.v_plan.sum() for s in sections)),
    )


def test_paper_size_data_is_frozen() -> None:
    got = fingerprint(bench_data.paper_size_sections(1))
    assert got[:2] == PAPER_1X[:2]
    np.testing.assert_allclose(got[2:], PAPER_1X[2:], rtol=1e-9)


def test_evaluator_data_is_frozen() -> None:
    sections = bench_data.evaluator_sections(8, 15, u_bound=bench_data.BOUNDED_U)
    got = fingerprint(sections)
    assert got[:2] == EVALUATOR_BOUNDED[:2]
    np.testing.assert_allclose(got[2:], EVALUATOR_BOUNDED[2:], rtol=1e-9)
    assert all(s.u_min == -2e-3 and s.u_max == 2e-3 for s in sections)


def test_pieces_are_the_whole_data_set_in_order() -> None:
    pieces = list(bench_data.paper_size_pieces(3, 1))
    assert len(pieces) == 3
    for piece in pieces:
        assert sum((s.steps - 1) * s.ts for s in piece) >= bench_data.PAPER_TRAIN_S
    names = [s.name for piece in pieces for s in piece]
    assert names == [s.name for s in bench_data.paper_size_sections(3)]


def test_bad_multiples_are_refused() -> None:
    with pytest.raises(ValueError, match="multiples must be >= 1"):
        next(bench_data.paper_size_pieces(0))
