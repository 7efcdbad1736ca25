"""``--settle``: the rows of each section that J leaves out, checked once for every
backend (design section 2: the first S seconds of each section run but do not count)."""

from __future__ import annotations

from collections.abc import Sequence

from lat_sim.closed_loop.cost import settle_rows
from lat_sim.closed_loop.section import PreparedSection

from lat_tuner.errors import BackendError


def check_settle(sections: Sequence[PreparedSection], settle_s: float) -> list[int]:
    """The rows J leaves out per section; BackendError naming a section left without rows."""
    try:
        first_rows = [settle_rows(settle_s, s.ts) for s in sections]
    except ValueError as err:
        raise BackendError(f"--settle: {err}") from err
    for section, first in zip(sections, first_rows, strict=True):
        if first > section.steps - 2:
            raise BackendError(
                f"--settle {settle_s:g} s leaves no row of section {section.name!r} "
                f"({section.steps} rows of {section.ts:g} s): give a shorter settle time"
            )
    return first_rows
