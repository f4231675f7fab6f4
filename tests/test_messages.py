"""User-facing messages: one line per exception, numbers as the user wrote them."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.env.config import speed_range
from mjhop.messages import first_line, plain
from mjhop.params import SettingError, check_setting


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


def test_numpy_values_are_shown_as_python_numbers() -> None:
    assert plain(np.float64(-9647.18)) == "-9647.18"
    assert plain((np.float64(0.1), np.int64(3), "x")) == "(0.1, 3, 'x')"
    assert plain(np.array([[1.5], [np.nan]])) == "[[1.5], [nan]]"


def test_setting_and_env_errors_name_numpy_values_plainly() -> None:
    """A value computed with numpy (a continuation's parameter, an agent's target) is named as
    the number it is."""
    with pytest.raises(SettingError, match=r"^nonphysical k_B=-9647\.18: ") as bad:
        check_setting("k_B", np.float64(-9647.18))
    assert "np." not in str(bad.value)
    with pytest.raises(ValueError, match=r"target_speed=\(0\.1, 5\.0\) m/s is outside") as bad:
        speed_range((np.float64(0.1), np.float64(5.0)), "target_speed")
    assert "np." not in str(bad.value)
