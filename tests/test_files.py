"""mjhop.files: a file under its final name is complete; bad output paths are one line; no
symlink is followed, a killed run's part file is kept, two writers to one path: one refuses."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjhop.files import (
    OutputBusy,
    atomic_write,
    check_out_dir,
    check_output,
    lock_path,
    part_path,
    write_text,
)


def test_a_file_appears_under_its_name_only_when_complete(tmp_path: Path) -> None:
    out = tmp_path / "a.json"
    with atomic_write(out) as part:
        part.write_text("1")
        assert part.parent == tmp_path and part != out and not out.exists()
        assert lock_path(out).read_text().strip() == str(os.getpid())
    assert out.read_text() == "1" and not part.exists() and not lock_path(out).exists()
    with pytest.raises(RuntimeError), atomic_write(out) as part:
        part.write_text("2")
        raise RuntimeError("interrupted")
    assert out.read_text() == "1" and not part.exists()  # the old file stays, no .part is left
    with pytest.raises(RuntimeError), atomic_write(tmp_path / "log", keep_partial=True) as part:
        assert part == part_path(tmp_path / "log") == tmp_path / f"log.{os.getpid()}.part"
        part.write_text("readable so far")
        raise RuntimeError("interrupted")
    assert part.read_text() == "readable so far" and not (tmp_path / "log").exists()
    write_text(out, "3")
    assert out.read_text() == "3" and sorted(p.name for p in tmp_path.iterdir()) == [
        "a.json",
        f"log.{os.getpid()}.part",
    ]


def test_bad_output_paths_are_one_line_naming_them(tmp_path: Path) -> None:
    assert check_output(tmp_path / "x.png", (".png",)) == tmp_path / "x.png"
    (tmp_path / "d.png").mkdir()
    for out, message in (
        (tmp_path / "x.jpg", r"unsupported figure extension '.jpg' for .*x.jpg; use one of .png"),
        (tmp_path / "no" / "x.png", r"cannot write .*x.png: folder .*no does not exist"),
        (tmp_path / "d.png", r"cannot write .*d.png: it is a directory"),
        (Path("/dev/null.png").with_name("null"), r"unsupported"),
    ):
        with pytest.raises(ValueError, match=message):
            check_output(out, (".png",), kind="figure")
    with pytest.raises(ValueError, match="/dev/null: it exists and is not a regular file"):
        check_output("/dev/null", ("",))
    (tmp_path / "file").write_text("")
    with pytest.raises(KeyError, match="it exists and is not a directory"):
        check_out_dir(tmp_path / "file", KeyError)
    check_out_dir(tmp_path / "new" / "dir")
    assert (tmp_path / "new" / "dir").is_dir()


def test_no_symlink_at_the_temporary_name_is_followed(tmp_path: Path) -> None:
    """A symlink planted where a writer used to put ``FILE.part`` (or its pid's part name)
    is left alone, and so is the file it points to."""
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "x.mcap"
    for name in ("x.mcap.part", part_path(out).name):
        (tmp_path / name).symlink_to(victim)
    with atomic_write(out, keep_partial=True) as part:
        assert not part.is_symlink()
        part.write_bytes(b"log")
    with atomic_write(tmp_path / "y.json") as part:
        assert not part.is_symlink()
        part.write_text("{}")
    assert victim.read_text() == "precious" and out.read_bytes() == b"log"


def test_a_killed_runs_part_file_is_never_overwritten(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    killed = part_path(out)
    killed.write_bytes(b"recoverable")  # as a killed run of a process with this pid leaves it
    with atomic_write(out, keep_partial=True) as part:
        assert part != killed
        part.write_bytes(b"new")
    assert killed.read_bytes() == b"recoverable" and out.read_bytes() == b"new"


def test_a_second_writer_to_one_path_refuses_naming_the_holder(tmp_path: Path) -> None:
    out = tmp_path / "x.json"
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time; from mjhop.files import atomic_write\n"
         f"with atomic_write({str(out)!r}) as p:\n"
         "    p.write_text('first'); print('held', flush=True); time.sleep(30)"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        with pytest.raises(
            OutputBusy, match=rf"being written by another process \(pid {holder.pid}"
        ):
            write_text(out, "second")
    finally:
        holder.kill()
        holder.wait(10)
    assert not out.exists()
    time.sleep(0.05)
    write_text(out, "third")  # a killed holder's lock is free (the kernel released it)
    assert out.read_text() == "third"


def test_a_directory_or_device_at_the_final_path_is_refused_by_the_writer(
    tmp_path: Path,
) -> None:
    (tmp_path / "d.json").mkdir()
    with pytest.raises(OSError, match="it is a directory"), atomic_write(tmp_path / "d.json"):
        pass
    assert (tmp_path / "d.json").is_dir() and len(list(tmp_path.iterdir())) == 1
