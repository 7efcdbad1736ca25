"""Property tests (hypothesis) of what bad data may do: the section loader
(lat_sim.closed_loop.section.load_section) on damaged ``.npz`` files, and ``lat_sim
prepare`` on damaged bags (a written MCAP cut anywhere, NaN anywhere, stamps out of order,
topics missing). Nothing may raise anything but the project's own errors (SimError; for
prepare: one line on stderr and exit 1 or 2), hang (a deadline per example), or leave a
partial output (every section written loads and is listed in prepare.json; a failed
prepare leaves nothing).

Examples are few and derandomized (the same on every run; no example database written):
the suite stays fast and CI cannot fail by chance. Raise ``max_examples`` locally to dig.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from lat_sim.cli import prepare as prepare_cli
from lat_sim.closed_loop.section import (
    ARRAY_NAMES,
    GEOMETRY_NAMES,
    PreparedSection,
    load_section,
    load_sections,
    save_section,
)
from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive
from lat_sim.data.synthetic import random_sections
from lat_sim.errors import SectionFormatError

from ..bag_samples import LANE, ODOM, write_messages
from ..drive_records import drive_records


def fast(examples: int) -> settings:
    return settings(
        max_examples=examples,
        deadline=10_000,  # ms per example; a hang fails it
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# -- the section loader ----------------------------------------------------------------


def _good_section_bytes() -> tuple[bytes, dict[str, np.ndarray]]:
    (section,) = random_sections(5, 1, duration_s=(1.0, 1.0))
    with tempfile.TemporaryDirectory() as folder:
        path = save_section(section, Path(folder) / "s.npz")
        return path.read_bytes(), section.arrays()


GOOD_NPZ, GOOD_ARRAYS = _good_section_bytes()


@st.composite
def damaged_npz(draw: st.DrawFn) -> bytes | dict[str, np.ndarray]:
    """A good section's file cut or with bytes changed, or its arrays with one changed."""
    kind = draw(st.sampled_from(["cut", "bytes", "value", "drop", "shape", "dtype"]))
    if kind == "cut":
        return GOOD_NPZ[: draw(st.integers(0, len(GOOD_NPZ) - 1))]
    if kind == "bytes":
        data = bytearray(GOOD_NPZ)
        for _ in range(draw(st.integers(1, 8))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return bytes(data)
    arrays = {k: v.copy() for k, v in GOOD_ARRAYS.items()}
    name = draw(st.sampled_from(sorted(arrays)))
    if kind == "value":
        value = arrays[name]
        if value.size:
            flat = value.reshape(-1)
            bad = draw(st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e308]))
            flat[draw(st.integers(0, flat.size - 1))] = bad
    elif kind == "drop":
        del arrays[name]
    elif kind == "shape":
        arrays[name] = arrays[name].reshape(-1)[: draw(st.integers(0, arrays[name].size))]
    else:
        arrays[name] = arrays[name].astype(draw(st.sampled_from(["U3", "complex128", "bool"])))
    return arrays


@fast(200)  # about 3 ms each
@given(damage=damaged_npz())
def test_a_damaged_section_file_loads_validated_or_is_a_section_format_error(
    damage: bytes | dict[str, np.ndarray],
) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "s.npz"
        if isinstance(damage, bytes):
            path.write_bytes(damage)
        else:
            np.savez(path, **damage)
        try:
            section = load_section(path)
        except SectionFormatError as err:
            assert str(path) in str(err)
            event("SectionFormatError")
            return
    event("loaded")
    assert isinstance(section, PreparedSection)
    for name in ARRAY_NAMES:
        value = np.asarray(getattr(section, name))
        assert not np.isnan(value).any(), name
    assert set(section.arrays()) <= {*ARRAY_NAMES, *GEOMETRY_NAMES}


def _with_shape(data: bytes, member: str, shape: str) -> bytes:
    """The .npz with the .npy header of one member claiming another shape."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as source, zipfile.ZipFile(out, "w") as target:
        for info in source.infolist():
            content = source.read(info)
            if info.filename == member:
                end = content.index(b"\n")
                header = re.sub(
                    r"'shape': \([^)]*\)", f"'shape': {shape}", content[:end].decode("latin1")
                )
                content = header.ljust(end).encode("latin1") + content[end:]
            target.writestr(info.filename, content)
    return out.getvalue()


def test_a_section_header_claiming_a_huge_array_is_a_section_format_error(
    tmp_path: Path,
) -> None:
    path = tmp_path / "huge.npz"
    path.write_bytes(_with_shape(GOOD_NPZ, "t.npy", "(99999999999,)"))
    with pytest.raises(SectionFormatError, match=r"huge\.npz"):
        load_section(path)


# -- prepare on damaged bags --------------------------------------------------------------

FIELDS = {
    ODOM: [
        ("pose.pose.position.x",),
        ("pose.pose.position.y",),
        ("pose.pose.orientation.z",),
        ("twist.twist.linear.x",),
        ("twist.twist.angular.z",),
    ],
    LANE: [("poses", "pose.position.x"), ("poses", "pose.position.y")],
}


def _drive_records() -> list:
    """A 10 s drive (10 Hz odometry and lanes) that gives one section when intact."""
    drive, _ = synthetic_drive(
        8, SyntheticDriveOptions(duration_s=10.0, odometry_rate_hz=10.0, lane_rate_hz=10.0)
    )
    return drive_records(drive)


RECORDS = _drive_records()


def _set(msg: object, dotted: str, value: float) -> None:
    *path, last = dotted.split(".")
    for part in path:
        msg = getattr(msg, part)
    setattr(msg, last, value)


def _with_stamp(msg: object, stamp_ns: int) -> None:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec  # type: ignore[attr-defined]  # rosbags messages are untyped


@st.composite
def damaged_bag(draw: st.DrawFn) -> tuple[list, float | None]:
    """Records of the drive with damage done to them, and a fraction to cut the written
    MCAP file to (None: not cut)."""
    import copy

    records = [list(r) for r in RECORDS]
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["nan", "stamp", "drop_topic", "drop_some"]))
        if kind == "nan":
            i = draw(st.integers(0, len(records) - 1))
            topic, msg = records[i][0], copy.deepcopy(records[i][3])
            (field, *inner) = draw(st.sampled_from(FIELDS[topic]))
            value = draw(st.sampled_from([math.nan, math.inf]))
            if inner:
                poses = msg.poses
                if poses:
                    _set(poses[draw(st.integers(0, len(poses) - 1))], inner[0], value)
            else:
                _set(msg, field, value)
            records[i][3] = msg
        elif kind == "stamp":
            i = draw(st.integers(0, len(records) - 1))
            msg = copy.deepcopy(records[i][3])
            _with_stamp(msg, records[i][2] - draw(st.integers(0, 3_000_000_000)))
            records[i][3] = msg
        elif kind == "drop_topic":
            topic = draw(st.sampled_from([ODOM, LANE]))
            records = [r for r in records if r[0] != topic]
        else:
            start = draw(st.integers(0, max(len(records) - 1, 0)))
            records = records[:start] + records[start + draw(st.integers(1, 40)) :]
    cut = draw(st.one_of(st.none(), st.floats(0.0, 0.999)))
    return [tuple(r) for r in records], cut


@pytest.mark.slow
@fast(40)  # up to 0.25 s each
@given(damage=damaged_bag())
def test_prepare_on_a_damaged_bag_writes_whole_sections_or_nothing(
    damage: tuple[list, float | None],
) -> None:
    records, cut = damage
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        bag = root / "bag"
        if records:
            write_messages(bag, records)
        else:
            bag.mkdir()
        if cut is not None:
            for file in bag.glob("*.mcap"):
                data = file.read_bytes()
                file.write_bytes(data[: int(len(data) * cut)])
        out = root / "out"
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                status = prepare_cli.main([str(bag), "-o", str(out)])
            except SystemExit as stop:
                status = stop.code
        lines = err.getvalue().splitlines()
        event(f"exit {status}")
        assert status in (0, 1, 2), err.getvalue()
        assert all(line.startswith("lat_sim prepare: ") for line in lines), lines
        errors = [line for line in lines if ": error: " in line]
        assert len(errors) == (0 if status == 0 else 1), lines
        assert sorted(p.name for p in root.iterdir()) == (
            ["bag", "out"] if status == 0 else ["bag"]
        )
        if status == 0:
            summary = json.loads((out / "prepare.json").read_text())
            listed = sorted(n for b in summary["bags"] for n in b["sections"])
            assert sorted(s.name for s in load_sections(out)) == listed


def test_the_drive_the_property_test_damages_gives_a_section_when_intact() -> None:
    with tempfile.TemporaryDirectory() as folder:
        bag = write_messages(Path(folder) / "bag", RECORDS)
        out = Path(folder) / "out"
        with contextlib.redirect_stdout(io.StringIO()):
            assert prepare_cli.main([str(bag), "-o", str(out)]) == 0
        assert load_sections(out)
