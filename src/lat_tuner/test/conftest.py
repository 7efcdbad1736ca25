from __future__ import annotations

import pytest
from lat_sim.section import PreparedSection
from lat_sim.synthetic import random_sections


@pytest.fixture(scope="session")
def small_data() -> tuple[list[PreparedSection], list[PreparedSection]]:
    """Four short training and two test sections with noisy lane estimates."""
    sections = random_sections(11, 6, duration_s=(6.0, 9.0))
    return sections[:4], sections[4:]
