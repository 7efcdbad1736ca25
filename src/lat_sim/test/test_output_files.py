"""Writing outputs safely (lat_sim.output_files): files whole or not at all, one
writer per folder, folders replaced in one step; nothing written through a link."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from lat_sim.output_files import (
    FolderBusyError,
    OutputFolderError,
    atomic_write,
    atomic_write_text,
    folder_lock,
    lock_path,
    staged_folder,
)

from lat_sim import output_files


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path: Path) -> None:
    path = atomic_write_text(tmp_path / "a.json", "old")

    def half(stream) -> None:
        stream.write(b"ne")
        raise OSError(28, "No space left on device")

    with pytest.raises(OutputFolderError, match=r"a\.json: No space left on device$"):
        atomic_write(path, half)
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_atomic_write_into_a_folder_or_under_a_file_is_one_error(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    with pytest.raises(OutputFolderError, match="it is a folder"):
        atomic_write_text(tmp_path / "d", "x")
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputFolderError, match="cannot write"):
        atomic_write_text(tmp_path / "f" / "x.json", "x")


def test_a_held_lock_refuses_a_second_writer_naming_the_first(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with folder_lock(out, "lat_sim prepare") as lock:
        assert lock == lock_path(out) == tmp_path / ".out.lock"
        holder = re.escape(f"lat_sim prepare (pid {os.getpid()} on ")
        with pytest.raises(FolderBusyError, match=rf"out is being written by {holder}"):
            with folder_lock(out, "other"):
                pass
    with folder_lock(out, "other"):  # released
        pass


def test_one_folder_has_one_lock_however_it_is_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "link").symlink_to(tmp_path, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    with folder_lock(Path("out"), "first"):
        for other in (tmp_path / "out", Path("sub/../out"), tmp_path / "link" / "out"):
            with pytest.raises(FolderBusyError, match="first"), folder_lock(other, "second"):
                pass
    monkeypatch.chdir(tmp_path / "link")
    with folder_lock(Path("."), "here") as lock:
        assert lock == tmp_path.parent / f".{tmp_path.name}.lock"
    assert not (tmp_path / "sub").exists()  # made for the lock, removed with it


def test_a_lock_held_by_another_process(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = (
        "import sys, time\n"
        "from lat_sim.output_files import folder_lock\n"
        f"with folder_lock({str(out)!r}, 'holder'):\n"
        "    print('locked', flush=True); sys.stdin.readline()\n"
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline() == "locked\n"
        with pytest.raises(FolderBusyError, match=rf"holder \(pid {child.pid} on "):
            with folder_lock(out, "me"):
                pass
    finally:
        child.communicate("\n", timeout=30)
    with folder_lock(out, "me"):  # the lock went with the process
        pass


@pytest.mark.parametrize("exchange", [True, False])
def test_a_staged_folder_replaces_the_target_only_on_commit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exchange: bool
) -> None:
    if not exchange:  # a system without renameat2: two renames
        monkeypatch.setattr(output_files, "_exchange", lambda a, b: False)
    target = tmp_path / "out"
    target.mkdir()
    (target / "old.npz").write_text("old")
    with pytest.raises(RuntimeError), staged_folder(target) as staging:
        (staging.path / "new.npz").write_text("new")
        raise RuntimeError("failed half-way")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert [p.name for p in target.iterdir()] == ["old.npz"]
    with staged_folder(target) as staging:
        (staging.path / "new.npz").write_text("new")
        staging.commit()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert [p.name for p in target.iterdir()] == ["new.npz"]


def test_a_new_target_gets_the_umask_permissions_and_stale_staging_goes(tmp_path: Path) -> None:
    stale = tmp_path / ".out.staging-killed"
    stale.mkdir()
    (stale / "half.npz").write_text("")
    with staged_folder(tmp_path / "out") as staging:
        staging.commit()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o777 & ~mask
