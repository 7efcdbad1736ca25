"""The prepare-memory benchmark runs the installed prepare and reads its peak memory."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from lat_sim.bench import prepare_memory

pytestmark = pytest.mark.slow


def test_the_benchmark_measures_prepare_on_each_bag_length(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    assert prepare_memory.main(["--minutes", "0.2,0.3", "--keep", str(tmp_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = result["rows"]
    assert [row["minutes"] for row in rows] == [0.2, 0.3]
    # Peak RSS of a Python process that imported numpy, rosbags and scipy: tens of MiB.
    assert all(30.0 < row["peak_rss_mib"] < 2000.0 and row["wall_s"] > 0 for row in rows)
    assert rows[0]["above_first_mib"] == 0.0
    assert "cores" in result["machine"]
    # The bags and the prepared sections it measured are where --keep says.
    assert (tmp_path / "bag_0.2min").is_dir() and any((tmp_path / "prepared_0.3min").glob("*.npz"))
