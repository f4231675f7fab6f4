"""The structs and codes shared with the C core: declared once (the ctypes structures), written
into the header the core is compiled with, and checked against the compiled core at load."""

from __future__ import annotations

import ctypes
import re

import pytest

from mjhop.sim.backends import build as _core
from mjhop.sim.backends import layout


def test_the_header_declares_every_field_and_code_in_order() -> None:
    text = layout.header()
    for cname, struct in layout.STRUCTS.items():
        body = re.search(r"typedef struct \{\n((?:  [^\n]*\n)*)\} " + cname + ";", text)
        assert body is not None, cname
        names = [
            re.sub(r"\[\d+\]$", "", line.split()[-1].rstrip(";")) for line in body[1].splitlines()
        ]
        assert names == [f[0] for f in struct._fields_]
    for code in layout.Code:
        assert f"{code.name} = {code.value}" in text


def test_the_compiled_core_has_the_ctypes_layout() -> None:
    lib = _core.load()
    if lib is None:
        pytest.skip("no C compiler here")
    layout.check(lib)  # raises on a mismatch
    for i, struct in enumerate(layout.STRUCTS.values()):
        assert lib.hop_sizeof(i) == ctypes.sizeof(struct)


class _Lying:
    """A core whose hop_state is one int longer than ctypes thinks."""

    class hop_sizeof:  # noqa: N801 (the C function's name)
        argtypes: list[object] = []
        restype: object = None

        def __new__(cls, i: int) -> int:  # type: ignore[misc]
            size = ctypes.sizeof(list(layout.STRUCTS.values())[i])
            return size + 4 * (i == 1)


def test_a_layout_mismatch_is_refused_at_load() -> None:
    with pytest.raises(ImportError, match=r"hop_state is \d+ bytes, ctypes' \d+"):
        layout.check(_Lying())  # type: ignore[arg-type]
