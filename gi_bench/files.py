"""Crash-safe file operations: atomic writes, atomic folder commits, safe deletes, a lock.

The rule everything here follows: a file or folder only ever appears under its final name
by one `os.replace`/`os.rename` after its content is complete and flushed, and a folder is
renamed to a dot-name before it is deleted. So a process killed at any moment (SIGKILL
included) leaves complete things under final names and scratch under dot-names only.
"""

from __future__ import annotations

import errno
import hashlib
import os
import secrets
import shutil
from pathlib import Path

from gi_bench.errors import GiBenchError

# Scratch names: a file or folder under one of these prefixes is never a finished output.
TEMP_PREFIX = ".tmp-"
TRASH_PREFIX = ".trash-"

_HASH_CHUNK = 1 << 20


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_HASH_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def new_token() -> str:
    """A short random token for scratch names (unique per process and call)."""
    return f"{os.getpid()}-{secrets.token_hex(4)}"


def scratch_owner_alive(name: str) -> bool:
    """Whether the process that made scratch entry `name` (``...-<pid>-<hex>``, `new_token`) still runs."""
    parts = name.rsplit("-", 2)
    if len(parts) != 3 or not parts[1].isdigit():
        return False  # not a name gi-bench makes: scratch of unknown origin
    pid = int(parts[1])
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def fsync_dir(path: str | os.PathLike) -> None:
    """Flush a folder's entries (renames, creations) to disk where the OS allows it."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_file(path: str | os.PathLike) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` via a temporary sibling and a rename."""
    atomic_write_with(path, lambda f: f.write(data))


def atomic_write_with(path: str | os.PathLike, write) -> None:
    """Call `write(f)` on a binary file object of a temporary sibling of `path`, fsync it, rename it
    over `path` and fsync the folder; on any failure the temporary file is removed."""
    path = Path(path)
    tmp = path.with_name(f"{TEMP_PREFIX}{path.name}-{new_token()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def make_temp_dir(parent: str | os.PathLike, label: str) -> Path:
    """Create a fresh scratch folder ``parent/.tmp-<label>-<token>``."""
    path = Path(parent) / f"{TEMP_PREFIX}{label}-{new_token()}"
    path.mkdir()
    return path


def commit_dir(tmp: str | os.PathLike, final: str | os.PathLike) -> None:
    """Flush every file in `tmp`, then rename it to `final` in one step.

    Raises `FileExistsError` when `final` already exists (never replaces content).
    """
    tmp, final = Path(tmp), Path(final)
    for p in sorted(tmp.iterdir()):
        if p.is_file():
            fsync_file(p)
    fsync_dir(tmp)
    if final.exists():
        raise FileExistsError(errno.EEXIST, "scene folder already exists", str(final))
    os.rename(tmp, final)
    fsync_dir(final.parent)


_RENAME_EXCHANGE = 2  # linux/fs.h


def exchange_dirs(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Swap two existing paths in one atomic step (Linux ``renameat2(RENAME_EXCHANGE)``, kernel >= 3.15).

    Returns False, changing nothing, where the call is unavailable (another OS, an old kernel or libc, a
    file system without it); callers then fall back to two renames. Used to replace a folder of content
    (a leaderboard site) so that a crash leaves either the old or the new one in place, never neither.
    """
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd = -100
    rc = renameat2(at_fdcwd, os.fsencode(os.fspath(a)), at_fdcwd, os.fsencode(os.fspath(b)), _RENAME_EXCHANGE)
    if rc != 0:
        err = ctypes.get_errno()
        if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
            return False
        raise OSError(err, os.strerror(err), os.fspath(b))
    fsync_dir(Path(b).parent)
    return True


def discard(path: str | os.PathLike) -> None:
    """Delete a file or folder tree safely: rename it to a dot-name first, then remove it.

    A kill during the removal leaves a ``.trash-*`` folder, never a half-deleted folder
    under a name that looks like content.
    """
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return
    if path.is_dir() and not path.is_symlink():
        if path.name.startswith((TEMP_PREFIX, TRASH_PREFIX)):
            aside = path
        else:
            aside = path.with_name(f"{TRASH_PREFIX}{path.name}-{new_token()}")
            os.rename(path, aside)
            fsync_dir(path.parent)
        shutil.rmtree(aside, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def check_writable_location(path: str | os.PathLike) -> str | None:
    """Why `path` cannot become a dataset folder, or None when it can. Creates nothing lasting.

    The nearest existing ancestor (or `path` itself) must be a folder where a file can be
    created; this is probed for real (and the probe removed at once) because permission
    bits do not tell the whole story (read-only mounts, root, special file systems).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        return f"--out {str(path)!r} is an existing file, not a folder; choose a folder path"
    probe_dir = path
    while not probe_dir.exists():
        if probe_dir.parent == probe_dir:
            break
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        return (
            f"--out {str(path)!r} cannot be created because {str(probe_dir)!r} is a file; "
            "choose a path under a folder"
        )
    probe = probe_dir / f"{TEMP_PREFIX}write-probe-{new_token()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        return (
            f"--out {str(path)!r} is not writable ({str(probe_dir)!r}: {reason}); "
            "choose a folder you can write to"
        )
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:
        pass
    return None


class DirectoryLock:
    """An exclusive advisory lock (flock) on a file; released when its process dies.

    Only one process may write a dataset folder at a time: a run removes the scratch
    folders of earlier runs, which must not belong to a live one.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._fd: int | None = None

    def acquire(self) -> None:
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise GiBenchError(
                f"{str(self.path.parent)!r} is being written by another gi-bench process; "
                "wait for it to finish or choose another --out"
            ) from None
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DirectoryLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
