"""The committed sample bags: they prepare, read the same through an independent
MCAP reader, and are remade byte for byte by their documented commands (the
``make bags`` lines of the Makefile, run here in-process through the same
``main`` the installed executables call)."""

from __future__ import annotations

import filecmp
import functools
from pathlib import Path

import numpy as np
import pytest
from lat_sim.cli import make_bag as make_bag_cli
from lat_sim.cli import prepare as prepare_cli
from lat_sim.closed_loop.section import load_sections
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import RawDrive

from .test_workspace import ROOT

BAGS = {
    "synthetic_highway": ["synthetic", "--seed", "1", "--duration", "90"],
    "udacity_hmb1": ["udacity", "--seed", "1"],
    "comma2k19_example1": ["comma", "--seed", "2"],
}


@functools.cache
def committed_drive(name: str) -> RawDrive:
    return read_raw_bag(ROOT / "bags" / name)


def test_bags_are_small_enough_to_commit() -> None:
    total = sum(f.stat().st_size for f in (ROOT / "bags").rglob("*") if f.is_file())
    assert total <= 15 * 1024 * 1024


@pytest.mark.slow
@pytest.mark.parametrize("name", BAGS)
def test_every_sample_bag_prepares(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    assert prepare_cli.main([str(ROOT / "bags" / name), "-o", str(tmp_path)]) == 0
    assert capsys.readouterr().err == ""
    sections = load_sections(tmp_path)
    assert sections and all(s.steps >= 61 for s in sections)
    duration = sum((s.steps - 1) * s.ts for s in sections)
    odometry = committed_drive(name).odometry
    span = (odometry.stamp_ns[-1] - odometry.stamp_ns[0]) / 1e9
    assert duration > 0.8 * span  # little is lost beyond the horizon at the end


@pytest.mark.parametrize("name", BAGS)
def test_sample_bag_reads_the_same_through_mcap_ros2(name: str) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = (ROOT / "bags" / name).glob("*.mcap")
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        odometry = [m for *_, m in reader.iter_decoded_messages(topics=["/vehicle/odom"])]
        # The lane models are counted undecoded and only the last one is decoded:
        # decoding thousands of Paths in pure Python is what made this test slow.
        lanes = list(reader.iter_messages(topics=["/lane_model"]))
        schema, channel, message = lanes[-1]
        last = DecoderFactory().decoder_for(channel.message_encoding, schema)(message.data)
    drive = committed_drive(name)
    assert len(odometry) == len(drive.odometry) and len(lanes) == len(drive.lanes)
    x = np.array([m.pose.pose.position.x for m in odometry])
    speed = np.array([m.twist.twist.linear.x for m in odometry])
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in odometry])
    np.testing.assert_array_equal(x, drive.odometry.x_m)
    np.testing.assert_array_equal(speed, drive.odometry.speed_mps)
    np.testing.assert_array_equal(stamps, drive.odometry.stamp_ns)
    points = np.array([[p.pose.position.x, p.pose.position.y] for p in last.poses])
    np.testing.assert_array_equal(points, drive.lanes[-1].points_xy)


@pytest.mark.slow
@pytest.mark.parametrize("name", BAGS)
def test_sample_bag_is_remade_byte_for_byte(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.chdir(ROOT)  # the real drives' default source is data/real of the workspace
    args = [*BAGS[name][:1], "-o", str(tmp_path / name), *BAGS[name][1:]]
    assert make_bag_cli.main(args) == 0, capsys.readouterr().err
    comparison = filecmp.dircmp(ROOT / "bags" / name, tmp_path / name)
    assert not comparison.left_only and not comparison.right_only
    same = [
        filecmp.cmp(ROOT / "bags" / name / file, tmp_path / name / file, shallow=False)
        for file in comparison.common_files
    ]
    if all(same):
        return  # byte for byte: the machine kind that made them
    # numpy and OpenBLAS choose kernels by CPU (AVX-512 or not): on another CPU kind the
    # remade bag's floats may differ in their last bits, which the real drives' fits
    # amplify (measured on an AMD EPYC against the committed Intel-made bags: odometry
    # positions 5.1e-9 m, yaws 2.5e-10 rad, lane points 1.2e-8 m; stamps, speeds and
    # message counts identical). Then every message is held to those scales instead.
    committed, remade = committed_drive(name), read_raw_bag(tmp_path / name)
    np.testing.assert_array_equal(remade.odometry.stamp_ns, committed.odometry.stamp_ns)
    np.testing.assert_array_equal(remade.odometry.speed_mps, committed.odometry.speed_mps)
    for field in ("x_m", "y_m"):
        np.testing.assert_allclose(
            getattr(remade.odometry, field), getattr(committed.odometry, field), rtol=0, atol=1e-7
        )
    np.testing.assert_allclose(
        remade.odometry.yaw_rad, committed.odometry.yaw_rad, rtol=0, atol=1e-8
    )
    assert len(remade.lanes) == len(committed.lanes)
    for ours, theirs in zip(remade.lanes, committed.lanes, strict=True):
        assert ours.stamp_ns == theirs.stamp_ns
        np.testing.assert_allclose(ours.points_xy, theirs.points_xy, rtol=0, atol=1e-7)
