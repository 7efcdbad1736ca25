import pytest
from lat_tuner.paper_sets import SET_NAMES, paper_dcfp, paper_tuned_cfp


def test_table_1_values_in_plain_units() -> None:
    a = paper_dcfp("A")
    assert a.as_tuple() == pytest.approx((14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3))
    assert paper_dcfp("j").w_curvature_accel == pytest.approx(8.46e4)
    assert SET_NAMES == tuple("ABCDEFGHIJ")


def test_table_2_values_and_decay() -> None:
    c = paper_tuned_cfp("C")
    assert c.w_lateral_offset == pytest.approx(12.9)
    assert c.decay == pytest.approx(0.992)
    assert all(paper_tuned_cfp(s).decay > 0.97 for s in SET_NAMES)


def test_unknown_set_names_the_valid_ones() -> None:
    with pytest.raises(KeyError, match="the paper's sets are A, B, C"):
        paper_dcfp("K")
