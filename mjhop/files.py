"""Output files: checked before the work starts, written whole or not at all.

:func:`check_output` checks an output path (its extension, its folder, write permission) and
:func:`check_out_dir` an output directory, each with a one-line error naming the path and what
is allowed. :func:`atomic_write` writes ``FILE.part`` and renames it to ``FILE`` only when the
writing has finished, so a file under its final name is always complete; on an error the
``.part`` file is removed, or kept for a writer whose partial output is readable (a run log).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

#: The suffix of a file being written (``FILE.part``, renamed to ``FILE`` when complete).
PART_SUFFIX = ".part"


def part_path(path: str | Path) -> Path:
    """The name ``path`` has while it is being written: ``FILE.part``."""
    p = Path(path)
    return p.with_name(p.name + PART_SUFFIX)


@contextmanager
def atomic_write(path: str | Path, *, keep_partial: bool = False) -> Iterator[Path]:
    """Yield ``FILE.part`` to write; rename it to ``path`` when the block ends normally. On an
    exception the ``.part`` file is removed, unless ``keep_partial``."""
    part = part_path(path)
    try:
        yield part
        os.replace(part, path)
    except BaseException:
        if not keep_partial:
            part.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write`)."""
    with atomic_write(path) as part:
        part.write_text(text)


def check_output(
    out: str | Path,
    formats: Sequence[str],
    error: type[Exception] = ValueError,
    kind: str = "output",
) -> Path:
    """``out`` as a Path if its extension is one of ``formats`` and its folder exists and is
    writable; else ``error`` with one line naming the path and what is allowed (``kind``: what
    the file is, for the message: "output", "figure")."""
    path = Path(out)
    if path.suffix.lower() not in formats:
        raise error(
            f"unsupported {kind} extension {path.suffix or '(none)'!r} for {path}; "
            f"use one of {', '.join(formats)}"
        )
    folder = path.parent
    if not folder.is_dir():
        raise error(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise error(f"cannot write {path}: permission denied")
    return path


def check_out_dir(out_dir: Path, error: type[Exception] = ValueError) -> None:
    """Create the output directory if needed and check that files can be written there."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out_dir):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        if isinstance(exc, FileExistsError):
            reason = "it exists and is not a directory"
        raise error(f"cannot write to output directory {out_dir}: {reason}") from None
