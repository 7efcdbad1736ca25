"""Writing outputs safely (lat_sim.output_files): files whole or not at all, one
writer per folder, folders replaced in one step, sets of files replaced together;
nothing written through a link."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from lat_sim.output_files import (
    FolderBusyError,
    OutputFolderError,
    atomic_write,
    atomic_write_text,
    file_set,
    folder_lock,
    lock_path,
    probe_output,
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


def test_a_killed_writers_temporary_goes_with_the_next_write_a_live_ones_stays(
    tmp_path: Path,
) -> None:
    dead = tmp_path / ".a.json.tmp-999999999-x.tmp"  # its process is gone
    live = tmp_path / f".a.json.tmp-{os.getppid()}-y.tmp"  # a writer still running
    other = tmp_path / ".b.json.tmp-999999999-z.tmp"  # another file's
    for path in (dead, live, other):
        path.write_text("half")
    atomic_write_text(tmp_path / "a.json", "whole")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["a.json", live.name, other.name])


def test_probe_output_says_in_one_line_why_an_output_cannot_be_written(
    tmp_path: Path, full_disk: object
) -> None:
    probe_output(tmp_path / "new" / "deeper")  # writable: nothing made, nothing left
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "afile").write_text("")
    with pytest.raises(OutputFolderError, match=r"afile: it exists and is not a folder$"):
        probe_output(tmp_path / "afile")
    with pytest.raises(OutputFolderError, match=r"afile/x: .*afile is not a folder$"):
        probe_output(tmp_path / "afile" / "x")
    with pytest.raises(OutputFolderError, match="cannot write to /proc/x: "):
        probe_output(Path("/proc/x"))
    (tmp_path / "full").mkdir()
    full_disk.fill(tmp_path / "full")  # type: ignore[attr-defined]  # the full_disk fixture is typed object
    with pytest.raises(OutputFolderError, match=r"full/out: No space left on device$"):
        probe_output(tmp_path / "full" / "out")
    assert list((tmp_path / "full").iterdir()) == []


def test_a_staged_folder_the_writer_makes_itself(tmp_path: Path) -> None:
    target = tmp_path / "bag"
    with staged_folder(target, make=False) as staging:
        assert not staging.path.exists() and staging.path.name == "bag"
        with pytest.raises(OutputFolderError, match="nothing was written"):
            staging.commit()
        staging.path.mkdir()
        (staging.path / "bag.mcap").write_text("data")
        staging.commit()
    assert (target / "bag.mcap").read_text() == "data"
    assert [p.name for p in tmp_path.iterdir()] == ["bag"]


@pytest.fixture
def small_tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A real 1 MiB tmpfs (where this process may mount one: root), else skipped."""
    mount = tmp_path / "tmpfs"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (the injected ENOSPC tests cover it)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=False)


def test_a_real_full_disk_leaves_the_old_file(small_tmpfs: Path) -> None:
    path = atomic_write_text(small_tmpfs / "report.json", "old")
    with pytest.raises(OutputFolderError, match=r"report\.json: No space left on device$"):
        atomic_write(path, lambda stream: stream.write(b"x" * 2 * 2**20))
    assert path.read_text() == "old" and [p.name for p in small_tmpfs.iterdir()] == [path.name]
    staged = small_tmpfs / "out"
    with pytest.raises(OutputFolderError, match="No space left on device"):
        with staged_folder(staged) as staging:
            atomic_write_text(staging.path / "a.npz", "y" * 2 * 2**20)
            staging.commit()
    assert not staged.exists() and [p.name for p in small_tmpfs.iterdir()] == [path.name]


def _write_set(folder: Path, files: dict[str, bytes], remove: tuple[str, ...] = ()) -> None:
    with file_set(folder, "report") as staged:
        for name, data in files.items():
            atomic_write(staged.path(name), lambda stream, data=data: stream.write(data))
        for name in remove:
            staged.remove(name)
        staged.commit()


def _contents(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


OLD_SET = {"tuned.yaml": b"old yaml", "report.json": b"old json", "report.md": b"old md"}
NEW_SET = {"tuned.yaml": b"new yaml", "report.json": b"new json", "report.md": b"new md"}


def test_a_file_set_failing_at_its_third_file_leaves_the_previous_set(tmp_path: Path) -> None:
    (tmp_path / "checkpoint.npz").write_bytes(b"not the set's")
    _write_set(tmp_path, OLD_SET)
    before = _contents(tmp_path)

    def full_disk(stream: object) -> None:
        raise OSError(28, "No space left on device")

    with pytest.raises(OutputFolderError, match=rf"^cannot write {tmp_path}/report\.md: No space"):
        with file_set(tmp_path, "report") as staged:
            atomic_write_text(staged.path("tuned.yaml"), "new yaml")
            atomic_write_text(staged.path("report.json"), "new json")
            atomic_write(staged.path("report.md"), full_disk)
            staged.commit()
    assert _contents(tmp_path) == before  # byte for byte, and no staging left
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before)
    with pytest.raises(KeyboardInterrupt):  # an interrupt before the commit: the same
        with file_set(tmp_path, "report") as staged:
            atomic_write_text(staged.path("tuned.yaml"), "new yaml")
            raise KeyboardInterrupt
    assert _contents(tmp_path) == before
    _write_set(tmp_path, NEW_SET)  # nothing beside the files once committed
    assert _contents(tmp_path) == {**NEW_SET, "checkpoint.npz": b"not the set's"}


def test_a_set_updates_some_files_and_removes_those_named(tmp_path: Path) -> None:
    _write_set(tmp_path, {**OLD_SET, "test_s1.png": b"plot"})
    _write_set(tmp_path, {"report.json": b"j2", "test_s2.png": b"p2"}, remove=("test_s1.png",))
    assert _contents(tmp_path) == {**OLD_SET, "report.json": b"j2", "test_s2.png": b"p2"}
    _write_set(tmp_path, {"report.md": b"m3"}, remove=("report.md", "absent.png"))
    assert (tmp_path / "report.md").read_bytes() == b"m3"  # written: not removed
    with pytest.raises(OutputFolderError, match="plain file names only"):
        with file_set(tmp_path, "report") as staged:
            staged.path("../escape")


KILL_AFTER_JOURNAL = """
import os, signal, sys
from pathlib import Path
from lat_sim import output_files

def killed(folder, journal):  # kill -9 between the journal and the renames
    os.kill(os.getpid(), signal.SIGKILL)

output_files._roll_forward = killed
with output_files.file_set(Path(sys.argv[1]), "report") as staged:
    for name in ("tuned.yaml", "report.json", "report.md"):
        output_files.atomic_write_text(staged.path(name), "new " + name)
    staged.commit()
"""


def test_a_writer_killed_after_its_journal_is_rolled_forward_by_the_next(
    tmp_path: Path,
) -> None:
    _write_set(tmp_path, OLD_SET)
    # The child imports the lat_sim under test (this worktree's or the installed one).
    import lat_planner  # lat_sim's __init__ imports it

    here = [str(Path(m.__file__).parents[1]) for m in (output_files, lat_planner)]
    path = os.pathsep.join([*here, *filter(None, [os.environ.get("PYTHONPATH")])])
    killed = subprocess.run(
        [sys.executable, "-c", KILL_AFTER_JOURNAL, str(tmp_path)],
        env={**os.environ, "PYTHONPATH": path},
    )
    assert killed.returncode == -9
    assert (tmp_path / ".report.commit").exists()  # the journal: every file is complete
    assert {n: (tmp_path / n).read_bytes() for n in OLD_SET} == OLD_SET  # before any rename
    with file_set(tmp_path, "report"):  # opening the set again finishes the commit
        pass
    assert _contents(tmp_path) == {n: f"new {n}".encode() for n in OLD_SET}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(OLD_SET)  # journal gone


def test_a_dead_writers_staging_is_removed_never_taken_a_live_ones_stays(
    tmp_path: Path,
) -> None:
    _write_set(tmp_path, OLD_SET)
    dead = tmp_path / ".report.set-999999999-x"  # its process is gone
    live = tmp_path / f".report.set-{os.getppid()}-y"  # a writer still running
    for staging in (dead, live):
        staging.mkdir()
        (staging / "report.json").write_text("half of a killed set")
    with file_set(tmp_path, "report"):  # no commit: nothing but the clean-up
        assert not dead.exists() and live.exists()
    assert _contents(tmp_path) == OLD_SET  # the killed set was never taken for output
    assert (live / "report.json").exists()
