"""Output files: checked before the work starts, written whole or not at all.

:func:`check_output` checks an output path (its extension, its folder, write permission, and
that it is a regular file or absent) and :func:`check_out_dir` an output directory, each with a
one-line error naming the path and what is allowed.

:func:`atomic_write` writes a file under a temporary name in the target's directory and renames
it to ``FILE`` (``os.replace``, after an ``fsync``) only when the writing has finished, so a
file under its final name is always whole:

- the temporary name is unique and made with ``O_CREAT | O_EXCL | O_NOFOLLOW``
  (``tempfile.mkstemp``), so no symlink and no other writer's file is ever written through;
- a writer whose partial output is readable (a run log: ``keep_partial``) writes
  ``FILE.<pid>.part`` (:func:`part_path`) and keeps it on an error: the ``.part`` of a killed
  run is never overwritten by the next run, and ``mjhop info`` reads it;
- two writers to one path: the second refuses. Each writer holds an advisory ``fcntl.flock``
  on ``.FILE.lock`` beside the target for the whole writing (the lock file holds the writer's
  pid and is removed by the writer when it is done); the second one's :class:`OutputBusy` names
  the holder's pid. Refusing was chosen over "the last rename wins": two runs that would
  overwrite each other's result are a mistake of the caller, and the refusal comes before the
  second run spends its time.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

#: The suffix of a run log being written (``FILE.<pid>.part``, renamed to ``FILE`` when whole).
PART_SUFFIX = ".part"


class OutputBusy(OSError):
    """Another process is writing the same output file (it holds its lock)."""


def part_path(path: str | Path, pid: int | None = None) -> Path:
    """The name a run log ``path`` has while process ``pid`` writes it: ``FILE.<pid>.part``.

    Parameters
    ----------
    path
        The log's final name.
    pid
        The writer's process id (None: this process).

    Returns
    -------
    Path
        ``FILE.<pid>.part`` beside ``path``.
    """
    p = Path(path)
    return p.with_name(f"{p.name}.{os.getpid() if pid is None else pid}{PART_SUFFIX}")


def lock_path(path: str | Path) -> Path:
    """The lock file of an output ``path``: ``.FILE.lock`` beside it.

    Parameters
    ----------
    path
        The output file.

    Returns
    -------
    Path
        The lock file's path.
    """
    p = Path(path)
    return p.with_name(f".{p.name}.lock")


@contextmanager
def output_lock(path: str | Path) -> Iterator[None]:
    """Hold the advisory lock of output ``path`` for the block. The lock file is removed on
    leaving; a lock file whose inode changed while it was being locked (removed by its holder)
    is tried again, so two writers never both hold it.

    Parameters
    ----------
    path
        The output file; its lock is :func:`lock_path`.

    Yields
    ------
    None
        While the lock is held (the lock file holds this process's pid).

    Raises
    ------
    OutputBusy
        One line naming the holder's pid, if another process holds the lock.
    OSError
        If the lock file cannot be made or locked.
    """
    lock = lock_path(path)
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            raise OSError(
                f"cannot write {path}: cannot make its lock {lock}: {_reason(exc)}"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise OSError(f"cannot lock {lock}: {_reason(exc)}") from None
            raise OutputBusy(
                f"{path} is being written by another process (pid {holder}, lock {lock}); "
                "wait for it or choose another --out"
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock, follow_symlinks=False).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # its holder removed it between our open and our lock: take the new one
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        lock.unlink(missing_ok=True)
        os.close(fd)


@contextmanager
def atomic_write(path: str | Path, *, keep_partial: bool = False) -> Iterator[Path]:
    """Yield a new, empty temporary file beside ``path`` to write; fsync it and rename it to
    ``path`` when the block ends normally. On an exception it is removed, unless
    ``keep_partial`` (then it is ``FILE.<pid>.part``, readable). The final path must be a
    regular file or absent (checked again at the rename); the block holds the output's lock
    (:func:`output_lock`).

    Parameters
    ----------
    path
        The final file.
    keep_partial
        Whether the temporary file is ``FILE.<pid>.part`` (:func:`part_path`) and kept on an
        exception; else a hidden unique name, removed.

    Yields
    ------
    Path
        The temporary file to write.

    Raises
    ------
    OSError
        If ``path`` is a directory or not a regular file, or no temporary file can be made.
    OutputBusy
        If another process is writing ``path``.
    """
    final = Path(path)
    _check_target(final, OSError)
    with output_lock(final):
        part = _new_part(final, keep_partial)
        try:
            yield part
            _fsync(part)
            _check_target(final, OSError)
            os.replace(part, final)
            _fsync_dir(final.parent)
        except BaseException:
            if not keep_partial:
                part.unlink(missing_ok=True)
            raise


def _new_part(final: Path, keep_partial: bool) -> Path:
    """The temporary file, created here (O_EXCL, no symlink followed), mode as by umask."""
    if keep_partial:
        base = part_path(final)
        for i in range(1000):
            part = (
                base if i == 0 else base.with_name(f"{final.name}.{os.getpid()}-{i}{PART_SUFFIX}")
            )
            try:
                fd = os.open(part, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666)
            except FileExistsError:
                continue  # a killed run of a process with this pid left it: keep it
            os.close(fd)
            return part
        raise OSError(f"cannot write {final}: too many {base.name} files")
    fd, name = tempfile.mkstemp(
        dir=final.parent, prefix=f".{final.stem}.", suffix=f"{PART_SUFFIX}{final.suffix}"
    )
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)
    os.close(fd)
    return Path(name)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems do not sync directories
    finally:
        os.close(fd)


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write`).

    Parameters
    ----------
    path
        The file.
    text
        Its new content.
    """
    with atomic_write(path) as part:
        part.write_text(text)


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _check_target(path: Path, error: type[Exception]) -> None:
    """``path`` is a regular file (or a symlink to one) or absent; else ``error``."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise error(f"cannot write {path}: {_reason(exc)}") from None
    if stat.S_ISDIR(mode):
        raise error(f"cannot write {path}: it is a directory; give a file name")
    if not stat.S_ISREG(mode):
        raise error(f"cannot write {path}: it exists and is not a regular file")


def check_output(
    out: str | Path,
    formats: Sequence[str],
    error: type[Exception] = ValueError,
    kind: str = "output",
) -> Path:
    """``out`` as a Path if its extension is one of ``formats``, it is a regular file or absent,
    and its folder exists and is writable; else ``error`` with one line naming the path and
    what is allowed.

    Parameters
    ----------
    out
        The output file.
    formats
        The allowed extensions (lower case, with the dot: ``".mcap"``).
    error
        The exception class raised for a bad path.
    kind
        What the file is, for the message: "output", "figure".

    Returns
    -------
    Path
        ``out`` as a Path.

    Raises
    ------
    Exception
        ``error``, if the extension is not allowed, the target is a directory or not a
        regular file, its folder is missing, or writing is not permitted.
    """
    path = Path(out)
    if path.suffix.lower() not in formats:
        raise error(
            f"unsupported {kind} extension {path.suffix or '(none)'!r} for {path}; "
            f"use one of {', '.join(formats)}"
        )
    _check_target(path, error)
    folder = path.parent
    if not folder.is_dir():
        raise error(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise error(f"cannot write {path}: permission denied")
    return path


def check_out_dir(out_dir: Path, error: type[Exception] = ValueError) -> None:
    """Create the output directory if needed and check that files can be written there.

    Parameters
    ----------
    out_dir
        The directory.
    error
        The exception class raised if it cannot be used.

    Raises
    ------
    Exception
        ``error``, naming the directory and the reason, if it cannot be created or written.
    """
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out_dir):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        if isinstance(exc, FileExistsError):
            reason = "it exists and is not a directory"
        raise error(f"cannot write to output directory {out_dir}: {reason}") from None
