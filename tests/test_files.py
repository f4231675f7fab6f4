"""mjhop.files: a file under its final name is complete; bad output paths are one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from mjhop.files import atomic_write, check_out_dir, check_output, part_path, write_text


def test_a_file_appears_under_its_name_only_when_complete(tmp_path: Path) -> None:
    out = tmp_path / "a.json"
    with atomic_write(out) as part:
        part.write_text("1")
        assert part == part_path(out) == tmp_path / "a.json.part" and not out.exists()
    assert out.read_text() == "1" and not part.exists()
    with pytest.raises(RuntimeError), atomic_write(out) as part:
        part.write_text("2")
        raise RuntimeError("interrupted")
    assert out.read_text() == "1" and not part.exists()  # the old file stays, no .part is left
    with pytest.raises(RuntimeError), atomic_write(tmp_path / "log", keep_partial=True) as part:
        part.write_text("readable so far")
        raise RuntimeError("interrupted")
    assert part.read_text() == "readable so far" and not (tmp_path / "log").exists()
    write_text(out, "3")
    assert out.read_text() == "3" and sorted(p.name for p in tmp_path.iterdir()) == [
        "a.json",
        "log.part",
    ]


def test_bad_output_paths_are_one_line_naming_them(tmp_path: Path) -> None:
    assert check_output(tmp_path / "x.png", (".png",)) == tmp_path / "x.png"
    for out, message in (
        (tmp_path / "x.jpg", r"unsupported figure extension '.jpg' for .*x.jpg; use one of .png"),
        (tmp_path / "no" / "x.png", r"cannot write .*x.png: folder .*no does not exist"),
    ):
        with pytest.raises(ValueError, match=message):
            check_output(out, (".png",), kind="figure")
    (tmp_path / "file").write_text("")
    with pytest.raises(KeyError, match="it exists and is not a directory"):
        check_out_dir(tmp_path / "file", KeyError)
    check_out_dir(tmp_path / "new" / "dir")
    assert (tmp_path / "new" / "dir").is_dir()
