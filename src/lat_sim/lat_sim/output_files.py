"""Writing outputs so that a failure, an interrupt or a second writer loses nothing.

The one helper for every output of the workspace (prepare, synthesize, make_bag,
make_dataset, tune, experiment, the checkpoints, play/replay ``--record``). It lives at
the package root so that ``lat_sim.data`` and ``lat_sim.closed_loop`` both import it
without one importing the other.

- :func:`atomic_write`: a file is written whole or not at all (a temporary file in the
  same folder, flushed to disk, renamed over the target). A link at the target is
  replaced, never written through. The temporary file names its writer's process id:
  one left by a killed writer (its process gone) is removed by the next write.
- :func:`probe_output`: before long work, a small file written, synced and removed
  where an output will go: a full disk, a folder that cannot be written, a path under
  ``/proc`` or a file where a folder is wanted is one line then, not after the work.
- :func:`folder_lock`: one writer per output folder. The lock is ``flock`` on a file
  *beside* the folder (``.NAME.lock``), so it survives the folder being swapped; a
  second writer is refused with who holds it. The file goes when the lock does (a
  writer that locked a file removed meanwhile opens the path again).
- :func:`staged_folder`: a folder written whole or not at all: everything goes into a
  staging folder beside the target (same file system), which replaces the target in one
  ``rename`` (``renameat2(RENAME_EXCHANGE)`` where the old one is kept until then) once
  all is written. Staging left by a killed writer is removed by the next one, under
  the lock; it is hidden (``.NAME.staging-...``) and never taken for output.
  ``make=False`` leaves the folder to be made by the writer (a rosbag2 writer makes its
  own bag folder).
- :func:`file_set`: several files of one folder replaced together (tune's tuned.yaml,
  report.json, report.md and plots), when the folder holds other files too (the
  checkpoint) so that it cannot be swapped whole. The files are staged in a hidden
  folder inside it; a journal (``.NAME.commit``) written atomically once all are
  complete lists them, then each is renamed over its target and the journal removed. A
  writer killed after the journal is rolled forward by the next opening of the set; one
  killed before it leaves staging that is removed (its process gone) and never taken for
  output. The folder holds the previous set or the new one, whole; nothing is left
  beside it once a commit is done.

Only :class:`OutputFolderError` (a :class:`~lat_sim.errors.SimError`) leaves this module;
messages name the path.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import os
import shutil
import signal
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

from lat_sim.errors import SimError

__all__ = [
    "FolderBusyError",
    "OutputFolderError",
    "atomic_write",
    "atomic_write_text",
    "cause",
    "check_replaceable",
    "file_set",
    "folder_lock",
    "lock_path",
    "probe_output",
    "staged_folder",
]


class OutputFolderError(SimError, OSError):
    """An output path cannot be written: not a folder, a link, busy, or a write failed
    (an OSError too: callers that catch a failed write as one keep doing so)."""


class FolderBusyError(OutputFolderError):
    """Another process holds the lock of an output folder."""


def _mode(default: int) -> int:
    """``default`` less the process umask (what a plain ``open``/``mkdir`` would give)."""
    mask = os.umask(0)
    os.umask(mask)
    return default & ~mask


def cause(err: BaseException) -> str:
    """The cause of a failed system call in words (``No space left on device``), without
    the errno number and the path that ``str(err)`` repeats; for an error that a library
    raised from one (rosbags' writer), that system call's; else ``str(err)``."""
    seen: set[int] = set()
    current: BaseException | None = err
    while current is not None and id(current) not in seen:
        if isinstance(current, OSError) and current.strerror:
            return current.strerror
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return str(err)


def _temporary_prefix(path: Path) -> str:
    return f".{path.name}.tmp-"


def _writer_gone(name: str, prefix: str) -> bool:
    """Whether the temporary ``name`` (``PREFIX<pid>-...``) was left by a process that
    no longer runs (on this host: outputs are written from one)."""
    pid_text = name[len(prefix) :].split("-", 1)[0]
    if not pid_text.isdigit():
        return False
    pid = int(pid_text)
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # another user's live process
        return False
    return False


def _remove_stale_temporaries(path: Path) -> None:
    """Remove what killed writers of ``path`` left beside it (their process is gone)."""
    prefix = _temporary_prefix(path)
    with contextlib.suppress(OSError):
        for stale in path.parent.glob(f"{glob_escape(prefix)}*.tmp"):
            if _writer_gone(stale.name, prefix) and not stale.is_dir():
                with contextlib.suppress(OSError):
                    stale.unlink()


def glob_escape(text: str) -> str:
    """``text`` with glob's special characters taken literally."""
    return "".join(f"[{c}]" if c in "*?[" else c for c in text)


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object]) -> Path:
    """Write a file whole or not at all: ``write(stream)`` fills a temporary file beside
    ``path``, which is synced and renamed over ``path``. A link at ``path`` is replaced
    by the file, not followed; on any error (an interrupt too) the temporary file is
    removed and ``path`` is as it was.

    Raises:
        OutputFolderError: the folder cannot be made or written, or ``path`` is a folder.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_dir() and not path.is_symlink():
            raise OutputFolderError(f"cannot write {path}: it is a folder")
        _remove_stale_temporaries(path)
        fd, temporary = tempfile.mkstemp(
            prefix=f"{_temporary_prefix(path)}{os.getpid()}-", suffix=".tmp", dir=path.parent
        )
    except OutputFolderError:
        raise
    except OSError as err:
        raise OutputFolderError(f"cannot write {path}: {_where(err, path)}") from err
    try:
        with os.fdopen(fd, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, _mode(0o666))  # mkstemp makes it 0600
        os.replace(temporary, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        if isinstance(err, OutputFolderError):
            raise
        if isinstance(err, OSError):
            raise OutputFolderError(f"cannot write {path}: {cause(err)}") from err
        raise
    return path


def _where(err: OSError, path: Path) -> str:
    """The cause, and the path it concerns where that is not ``path`` itself."""
    concerned = err.filename
    if concerned is not None and Path(os.fsdecode(concerned)) != path:
        return f"{cause(err)} ({os.fsdecode(concerned)})"
    return cause(err)


def probe_output(path: str | Path, folder: bool = True) -> None:
    """Check before long work that an output can be written at ``path``: a folder
    (``folder=True``) to make or fill, or a file. The nearest existing folder at or
    above where the output goes gets a small file, synced and removed. Nothing is left
    (folders are not made).

    Raises:
        OutputFolderError: one line naming ``path`` and the cause (a file where a folder
            is wanted, a folder where a file is, not writable, no space, a path the
            system does not let one write, such as one under ``/proc``).
    """
    path = Path(path)
    above = path  # where the error is, should the first look at the path fail
    try:
        if folder and path.exists() and not path.is_dir():
            raise OutputFolderError(f"cannot write to {path}: it exists and is not a folder")
        if not folder and path.is_dir():
            raise OutputFolderError(f"cannot write {path}: it is a folder")
        above = path if folder else path.parent
        while not above.exists() and not above.is_symlink():
            above = above.parent
        if not above.is_dir():
            raise OutputFolderError(f"cannot write to {path}: {above} is not a folder")
        fd, probe = tempfile.mkstemp(prefix=f".probe-{os.getpid()}-", suffix=".tmp", dir=above)
    except OutputFolderError:
        raise
    except OSError as err:
        where = "" if above == path else f" (in {above})"
        raise OutputFolderError(f"cannot write to {path}: {cause(err)}{where}") from err
    try:
        try:
            os.write(fd, b"lat-tuning: can this folder be written?\n")
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as err:
        raise OutputFolderError(f"cannot write to {path}: {cause(err)}") from err
    finally:
        with contextlib.suppress(OSError):
            os.unlink(probe)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    return atomic_write(path, lambda stream: stream.write(text.encode("utf-8")))


def check_replaceable(
    output: Path, overwrite: bool, owned: Callable[[Path], bool], what: str
) -> None:
    """Refuse to replace ``output`` unless it is absent, an empty folder, or (with
    ``overwrite``) a folder of which ``owned`` says every entry is one the command
    writes (``what`` names them: "prepared sections", "a bag"). Call it under the lock.

    Raises:
        OutputFolderError: one line saying why and what to do.
    """
    if output.is_symlink():
        raise OutputFolderError(f"{output} is a link: give the folder itself")
    if not output.exists():
        return
    if not output.is_dir():
        raise OutputFolderError(f"{output} exists and is not a folder")
    entries = sorted(output.iterdir())
    if not entries:
        return
    if not overwrite:
        raise OutputFolderError(
            f"{output} already holds {what} ({entries[0].name}); pass --overwrite to replace "
            "it whole, or choose another output"
        )
    for entry in entries:
        if entry.is_symlink() or not owned(entry):
            raise OutputFolderError(
                f"{output} holds {entry.name}, which is not part of {what}: --overwrite "
                f"replaces only {what}; move {entry.name} away or choose another output"
            )


def lock_path(folder: Path) -> Path:
    """The lock file of an output folder: ``.NAME.lock`` beside it."""
    return folder.parent / f".{folder.name}.lock"


def _make_folders(folder: Path) -> list[Path]:
    """``mkdir -p folder``; return the folders it made, innermost first."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        folder = folder.parent
    for made in reversed(missing):
        made.mkdir(exist_ok=True)
    return missing


def _open_lock(lock: Path, folder: Path) -> int:
    """An open descriptor of ``lock`` holding its flock; FolderBusyError if another does."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            who = os.pread(fd, 512, 0).decode("utf-8", "replace").strip() or "another process"
            os.close(fd)
            raise FolderBusyError(
                f"{folder} is being written by {who} (lock {lock}); wait for it to finish "
                "or choose another output"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        # The holder before removes the file as it lets go: a lock on a file that is no
        # longer the one at the path holds nothing. Open the path again.
        held = os.fstat(fd)
        try:
            now = os.stat(lock, follow_symlinks=False)
        except FileNotFoundError:
            now = None
        if now is not None and (now.st_dev, now.st_ino) == (held.st_dev, held.st_ino):
            return fd
        os.close(fd)


@contextlib.contextmanager
def folder_lock(folder: str | Path, holder: str) -> Iterator[Path]:
    """Hold the lock of ``folder`` (which need not exist yet; its parents are made, and
    removed again if the folder is still not there when the lock is let go).

    ``holder`` says who is writing (e.g. ``lat_sim prepare``); a second writer is refused
    with it, the process id and the host. The lock file is removed when the lock is let go.

    Raises:
        FolderBusyError: another process holds the lock.
        OutputFolderError: the lock file cannot be made (parent not writable, ...).
    """
    shown = Path(folder)
    # One lock per folder, however it is named (relative, "..", through a link, ".").
    folder = shown.resolve()
    lock = lock_path(folder)
    made: list[Path] = []
    try:
        made = _make_folders(folder.parent)
        fd = _open_lock(lock, shown)
    except OSError as err:
        _remove_empty(made)
        if isinstance(err, OutputFolderError):
            raise
        raise OutputFolderError(f"cannot write to {shown}: {_where(err, shown)}") from err
    try:
        since = time.strftime("%Y-%m-%d %H:%M:%S")
        text = f"{holder} (pid {os.getpid()} on {socket.gethostname()}, since {since})\n"
        with contextlib.suppress(OSError):  # who holds it is a courtesy; the lock is flock
            os.ftruncate(fd, 0)
            os.pwrite(fd, text.encode("utf-8"), 0)
        yield lock
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)  # while still holding it (see _open_lock)
        os.close(fd)
        if not folder.exists():
            _remove_empty(made)


def _remove_empty(folders: list[Path]) -> None:
    for made in folders:
        with contextlib.suppress(OSError):
            made.rmdir()


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2); False where the system cannot."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    result = renameat2(
        _AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), ctypes.c_uint(_RENAME_EXCHANGE)
    )
    if result == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


_HELD_SIGNALS = {signal.SIGINT, signal.SIGTERM}  # SIGTERM: the CLIs raise on it as on Ctrl-C


@contextlib.contextmanager
def _interrupts_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for a few system calls that must not be cut between
    (they are delivered once these are done)."""
    main = threading.current_thread() is threading.main_thread()
    if main:
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD_SIGNALS)
    try:
        yield
    finally:
        if main:  # unblock only what this blocked (a caller may hold some itself)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD_SIGNALS - blocked)


def _commit(staged: Path, target: Path) -> None:
    """Put ``staged`` (inside its staging folder) in the place of ``target`` (absent, or
    a folder): one rename. An old target ends up beside ``staged``, in the staging
    folder, which the caller removes."""
    _fsync_folder(staged)
    with _interrupts_held():
        if not target.exists() and not target.is_symlink():
            os.rename(staged, target)
        elif _exchange(staged, target):
            pass  # staged now holds the old folder; the caller's cleanup removes it
        else:
            old = staged.with_name(staged.name + "-old")
            os.rename(target, old)
            try:
                os.rename(staged, target)
            except BaseException:
                os.rename(old, target)
                raise
    _fsync_folder(target.parent)


class StagedFolder:
    """What :func:`staged_folder` yields: ``path`` to write into, ``commit()`` when done."""

    def __init__(self, path: Path, target: Path) -> None:
        self.path = path
        self.target = target
        self.committed = False

    def commit(self) -> None:
        """Replace the target by what was written (raises OutputFolderError on failure)."""
        if not self.path.is_dir():
            raise OutputFolderError(f"cannot write {self.target}: nothing was written")
        try:
            _commit(self.path, self.target)
        except OSError as err:
            raise OutputFolderError(f"cannot write {self.target}: {cause(err)}") from err
        self.committed = True


def _staging_prefix(target: Path) -> str:
    return f".{target.name}.staging-"


def _remove_stale_staging(target: Path) -> None:
    """Remove what a killed writer of ``target`` left beside it (call under the lock:
    no writer of ``target`` runs but this one)."""
    for stale in target.parent.glob(f"{glob_escape(_staging_prefix(target))}*"):
        if stale.is_dir() and not stale.is_symlink():
            shutil.rmtree(stale, ignore_errors=True)


@contextlib.contextmanager
def staged_folder(target: str | Path, make: bool = True) -> Iterator[StagedFolder]:
    """A folder ``path`` to write, in a staging folder beside ``target`` (same file
    system), that replaces ``target`` on ``commit()``; without a commit (an error, an
    interrupt) it is removed and ``target`` is as it was. ``make=False``: ``path`` does
    not exist yet, the writer makes it (a rosbag2 writer wants a new folder). Call it
    under :func:`folder_lock` of the same target; the caller decides what may be
    replaced. The new folder gets the old one's permissions (or the umask's).

    Raises:
        OutputFolderError: the staging folder cannot be made.
    """
    target = Path(target)
    try:
        _remove_stale_staging(target)
        staging = Path(
            tempfile.mkdtemp(prefix=f"{_staging_prefix(target)}{os.getpid()}-", dir=target.parent)
        )
    except OSError as err:
        raise OutputFolderError(f"cannot write to {target}: {_where(err, target)}") from err
    try:
        path = staging / target.name
        if make:
            mode = target.stat().st_mode & 0o7777 if target.is_dir() else _mode(0o777)
            path.mkdir()
            os.chmod(path, mode)
    except OSError as err:
        shutil.rmtree(staging, ignore_errors=True)
        raise OutputFolderError(f"cannot write to {target}: {cause(err)}") from err
    try:
        yield StagedFolder(path, target)
    except SimError as err:  # name the output, not its staging name (a writer's error too)
        shown = str(err).replace(str(path), str(target))
        if shown == str(err):
            raise
        raise type(err)(shown) from err
    finally:
        # Not committed: what was written; committed: the old folder, swapped out.
        shutil.rmtree(staging, ignore_errors=True)


def _set_staging_prefix(name: str) -> str:
    return f".{name}.set-"


def _journal_path(folder: Path, name: str) -> Path:
    return folder / f".{name}.commit"


def _read_json(path: Path) -> object:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as err:
        why = cause(err) if isinstance(err, OSError) else f"not JSON ({err})"
        raise OutputFolderError(f"cannot read {path}: {why}") from err


def _plain_names(value: object, path: Path) -> list[str]:
    """``value`` as a list of plain file names (no folder, no ``..``) or one error."""
    if not isinstance(value, list) or not all(
        isinstance(n, str) and n and "/" not in n and n not in (".", "..") for n in value
    ):
        raise OutputFolderError(f"cannot read {path}: not a list of file names")
    return list(value)


def _roll_forward(folder: Path, journal: Path) -> None:
    """Finish the commit ``journal`` records: every staged file still in its staging
    folder renamed over its target (the others are in place already), what the set no
    longer holds removed, the journal and the staging folder removed. Every step can be
    repeated, so a writer killed here is finished by the next."""
    record = _read_json(journal)
    if not isinstance(record, dict) or not isinstance(record.get("staging"), str):
        raise OutputFolderError(f"cannot read {journal}: not a commit journal")
    staging = folder / Path(record["staging"]).name
    for member in _plain_names(record.get("files"), journal):
        with contextlib.suppress(FileNotFoundError):  # renamed before a kill
            os.replace(staging / member, folder / member)
    for member in _plain_names(record.get("remove", []), journal):
        with contextlib.suppress(FileNotFoundError, IsADirectoryError):
            os.unlink(folder / member)
    _fsync_folder(folder)
    os.unlink(journal)
    _fsync_folder(folder)
    shutil.rmtree(staging, ignore_errors=True)


def _recover_set(folder: Path, name: str) -> None:
    """Before a set is written: an interrupted commit rolled forward (its journal says
    every staged file was complete), then staging of killed writers removed (no journal:
    a partial set, never output). A live writer's staging is left alone."""
    prefix = _set_staging_prefix(name)
    journal = _journal_path(folder, name)
    if journal.exists():
        record = _read_json(journal)
        staged = record.get("staging") if isinstance(record, dict) else None
        ours = isinstance(staged, str) and staged.startswith(f"{prefix}{os.getpid()}-")
        if isinstance(staged, str) and not ours and not _writer_gone(staged, prefix):
            raise FolderBusyError(
                f"{folder} is being written: {journal} is the commit of a running process; "
                "wait for it to finish or choose another output"
            )
        with _interrupts_held():
            _roll_forward(folder, journal)
    for stale in folder.glob(f"{glob_escape(prefix)}*"):
        if stale.is_dir() and not stale.is_symlink() and _writer_gone(stale.name, prefix):
            shutil.rmtree(stale, ignore_errors=True)


class FileSet:
    """What :func:`file_set` yields: ``path(NAME)`` to write each file at, ``remove(NAME)``
    for a file of the last set that the new one does not have, ``commit()`` to put them
    all in place."""

    def __init__(self, folder: Path, name: str, staging: Path) -> None:
        self.folder = folder
        self.name = name
        self.staging = staging
        self.removed: set[str] = set()
        self.committed = False

    def _checked(self, member: str) -> str:
        if not member or "/" in member or member.startswith("."):
            raise OutputFolderError(
                f"cannot write {self.folder / member}: a set holds plain file names only"
            )
        return member

    def path(self, member: str) -> Path:
        """Where to write the set's file ``member`` (a plain name in the folder)."""
        return self.staging / self._checked(member)

    def remove(self, member: str) -> None:
        """Remove ``member`` from the folder with the commit, unless it is written (the
        last set's file that this one replaces by nothing: a plot no longer made)."""
        self.removed.add(self._checked(member))

    def commit(self) -> None:
        """Put every file written in place of its namesake in the folder, and remove
        what :meth:`remove` named, together.

        Raises:
            OutputFolderError: nothing could be put in place (the folder is as it was),
                or a rename failed after the journal (the next opening finishes it).
        """
        members = sorted(
            p.name for p in self.staging.iterdir() if p.is_file() and not p.name.startswith(".")
        )
        try:
            for member in members:
                target = self.folder / member
                if target.is_dir() and not target.is_symlink():
                    raise OutputFolderError(f"cannot write {target}: it is a folder")
                fd = os.open(self.staging / member, os.O_RDONLY)
                try:
                    os.fsync(fd)  # complete on disk before the journal says so
                finally:
                    os.close(fd)
            _fsync_folder(self.staging)
            journal = _journal_path(self.folder, self.name)
            record = {
                "staging": self.staging.name,
                "files": members,
                "remove": sorted(self.removed - set(members)),
            }
            with _interrupts_held():
                atomic_write_text(journal, json.dumps(record, indent=1) + "\n")
                self.committed = True  # from here on the set is the new one
                _roll_forward(self.folder, journal)
        except OutputFolderError:
            raise
        except OSError as err:
            raise OutputFolderError(
                f"cannot write {self.folder / self.name}: {cause(err)}"
                + ("; the next write puts the new set in place" if self.committed else "")
            ) from err


@contextlib.contextmanager
def file_set(folder: str | Path, name: str) -> Iterator[FileSet]:
    """Files of ``folder`` written as one set ``name`` (hidden names ``.NAME.*`` in the
    folder are its own): each is written at ``path(FILE)`` in a staging folder inside
    ``folder`` (same file system), and ``commit()`` puts all in place together. Without a
    commit (an error, an interrupt) the staging is removed and the folder is as it was;
    a kill at any moment leaves the previous set or the new one (see the module).

    Files of the folder not written are kept, unless ``remove(FILE)`` names them. Opening
    a set first finishes or removes what an interrupted writer left. Call it under
    :func:`folder_lock` of ``folder`` where other processes may write it.

    Raises:
        OutputFolderError: the folder or its staging cannot be made, or a journal is
            unreadable.
        FolderBusyError: a running process is committing a set of the same name.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _recover_set(folder, name)
        staging = Path(
            tempfile.mkdtemp(prefix=f"{_set_staging_prefix(name)}{os.getpid()}-", dir=folder)
        )
    except OutputFolderError:
        raise
    except OSError as err:
        raise OutputFolderError(f"cannot write to {folder}: {_where(err, folder)}") from err
    files = FileSet(folder, name, staging)
    try:
        yield files
    except OutputFolderError as err:  # name the output, not its staging name
        shown = str(err).replace(f"{staging}{os.sep}", f"{folder}{os.sep}")
        if shown == str(err):
            raise
        raise OutputFolderError(shown) from err
    finally:
        if not _journal_path(folder, name).exists():  # else the next opening finishes it
            shutil.rmtree(staging, ignore_errors=True)
