"""User-facing messages: one line per exception."""

from __future__ import annotations

import pytest

from mjhop.messages import first_line


@pytest.mark.parametrize(
    ("exc", "typed", "want"),
    [
        (ValueError("  XML Error: bad tag\nElement 'x', line 3\n"), False, "XML Error: bad tag"),
        (ValueError("XML Error: bad tag\nline 3"), True, "ValueError: XML Error: bad tag"),
        (RuntimeError(""), False, "RuntimeError"),
        (RuntimeError(" \n "), True, "RuntimeError"),
    ],
)
def test_an_exception_is_shown_by_its_first_line_or_its_type(
    exc: BaseException, typed: bool, want: str
) -> None:
    assert first_line(exc, typed) == want
