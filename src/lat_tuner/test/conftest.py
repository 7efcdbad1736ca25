from __future__ import annotations

from pathlib import Path

import pytest
from lat_sim.closed_loop.section import PreparedSection, save_section
from lat_sim.data.synthetic import random_sections
from lat_tuner.backends.base import InProcessBackend


@pytest.fixture(scope="session")
def small_data() -> tuple[list[PreparedSection], list[PreparedSection]]:
    """Four short training and two test sections with noisy lane estimates."""
    sections = random_sections(11, 6, duration_s=(6.0, 9.0))
    return sections[:4], sections[4:]


@pytest.fixture
def prepared(tmp_path: Path, small_data: tuple) -> Path:
    """small_data written as a prepared folder with train/ and test/."""
    train, test = small_data
    for group, sections in (("train", train), ("test", test)):
        for section in sections:
            save_section(section, tmp_path / "data" / group / f"{section.name}.npz")
    return tmp_path / "data"


Calls = dict[str, list[dict[str, object]]]


def _recording_class(name: str, calls: list[dict[str, object]]) -> type:
    """A stand-in for the backend class ``name``: records how it was constructed
    and evaluates in process (no cluster, no planner nodes, no ROS)."""

    class Recorder(InProcessBackend):
        def __init__(
            self,
            sections: list[PreparedSection],
            dcfp: object,
            *args: object,
            **kwargs: object,
        ) -> None:
            calls.append({"args": args, **kwargs})
            settle_s = kwargs.get("settle_s", args[0] if args else 0.0)
            super().__init__(sections, dcfp, settle_s)  # type: ignore[arg-type]  # the parent class takes these

    Recorder.__name__ = Recorder.__qualname__ = name  # what backend_name reads
    return Recorder


@pytest.fixture
def backend_calls(monkeypatch: pytest.MonkeyPatch) -> Calls:
    """The dask, ros and reference backend classes replaced by recorders; returns
    backend name -> the keyword arguments of each construction."""
    from lat_tuner.backends import base, dask_cluster, ros_pairs

    calls: Calls = {"dask": [], "ros": [], "reference": []}
    monkeypatch.setattr(dask_cluster, "DaskBackend", _recording_class("DaskBackend", calls["dask"]))
    monkeypatch.setattr(ros_pairs, "RosBackend", _recording_class("RosBackend", calls["ros"]))
    monkeypatch.setattr(
        base, "ReferenceBackend", _recording_class("ReferenceBackend", calls["reference"])
    )
    return calls
