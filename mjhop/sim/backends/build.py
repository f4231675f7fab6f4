"""Build and load the C stepping core (``_core.c``, with the rigid stance of ``_rigid.c`` and the
fleet of ``_fleet.c``) with ctypes.

The core is compiled with the header of :mod:`mjhop.sim.backends.layout` (its structs and stepping
codes), once per (source, header, MuJoCo version) against the headers and the
``libmujoco`` that ship in the ``mujoco`` wheel, into a cache directory (``$MJHOP_CACHE``, else
``$XDG_CACHE_HOME/mjhop``, else ``~/.cache/mjhop``), written under a temporary name and renamed,
so concurrent worker processes never load a half-written library. Without a C compiler
:func:`load` returns ``None`` and the simulator uses its Python backend (same numbers, slower).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import mujoco

from mjhop.sim.backends import layout

#: The C sources, package data of ``mjhop`` (compiled from where they are installed): the
#: stepping core, the rigid stance and the fleet (N hoppers per call, on threads).
SOURCES = tuple(
    files("mjhop.sim.backends").joinpath(name) for name in ("_core.c", "_rigid.c", "_fleet.c")
)


def _include_and_lib() -> tuple[Path, Path]:
    root = Path(mujoco.__file__).resolve().parent
    libs = sorted(root.glob("libmujoco.so*")) + sorted(root.glob("libmujoco*.dylib"))
    if not libs:
        raise FileNotFoundError(f"no libmujoco in {root}")
    return root / "include", libs[0]


def _cache_dir() -> Path:
    env = os.environ.get("MJHOP_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mjhop"


def _build(target: Path) -> None:
    include, lib = _include_and_lib()
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise FileNotFoundError("no C compiler (cc/gcc) on PATH")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".so.part")
    os.close(fd)
    try:
        with tempfile.TemporaryDirectory() as gen:
            Path(gen, "_core_layout.h").write_text(layout.header())
            sources = []
            for k, src in enumerate(SOURCES):  # package data may sit in a zip: copy it out
                sources.append(str(Path(gen, f"{k}_{src.name}")))
                Path(sources[-1]).write_bytes(src.read_bytes())
            cmd = [
                cc, "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-pthread",
                f"-I{include}", f"-I{gen}", *sources, "-o", tmp, str(lib),
                f"-Wl,-rpath,{lib.parent}",
            ]  # fmt: skip
            subprocess.run(cmd, check=True, capture_output=True, text=True)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@cache
def load() -> ctypes.CDLL | None:
    """The compiled core, building it if needed; ``None`` if it cannot be built here.

    Returns
    -------
    ctypes.CDLL | None
        The loaded library with its functions' signatures set; ``None`` with
        ``MJHOP_BACKEND=python``, without a C compiler or ``libmujoco``, or when the build
        fails (with a warning).

    Raises
    ------
    ImportError
        If the loaded core's struct sizes differ from ctypes' (:func:`layout.check
        <mjhop.sim.backends.layout.check>`).
    """
    if os.environ.get("MJHOP_BACKEND") == "python":
        return None
    text = b"".join(src.read_bytes() for src in SOURCES)
    text += layout.header().encode() + mujoco.__version__.encode()
    key = hashlib.sha256(text).hexdigest()[:16]
    target = _cache_dir() / f"core-{key}.so"
    try:
        if not target.exists():
            _build(target)
        lib = ctypes.CDLL(str(target))
    except subprocess.CalledProcessError as exc:
        warnings.warn(
            f"mjhop: building the C core failed, using Python:\n{exc.stderr}", stacklevel=2
        )
        return None
    except OSError:
        return None
    layout.check(lib)
    p, dp, st = ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(layout.HopState)
    const = ctypes.POINTER(layout.HopConst)
    lib.hop_advance.argtypes = [p, p, const, st, dp, dp, dp, ctypes.c_double, ctypes.c_long, p]
    lib.hop_advance.restype = ctypes.c_int
    lib.hop_sample_due.argtypes = [p]
    lib.hop_sample_due.restype = None
    lib.hop_rigid_normal_force.argtypes = [p, p]
    lib.hop_rigid_normal_force.restype = ctypes.c_double
    lib.hop_force_here.argtypes = [p, p, const, st]
    lib.hop_force_here.restype = ctypes.c_double
    for name in ("hop_controlled_step", "hop_torques"):
        getattr(lib, name).argtypes = [p, p, const, st]
        getattr(lib, name).restype = None
    lib.hop_controlled_steps.argtypes = [p, p, const, st, ctypes.c_long]
    lib.hop_controlled_steps.restype = None
    for name in ("hop_land_touchdown", "hop_land_liftoff", "hop_land_here"):
        getattr(lib, name).argtypes = [p, p, const, st, dp]
        getattr(lib, name).restype = None
    rigid: list[Any] = [p, p, const, st, ctypes.POINTER(layout.HopRigid)]
    for name in ("hop_rigid_impact", "hop_rigid_sync"):
        getattr(lib, name).argtypes = rigid
    lib.hop_rigid_impact.restype = ctypes.c_int
    lib.hop_rigid_sync.restype = None
    lib.hop_rigid_stance.argtypes = [*rigid, ctypes.c_double, ctypes.c_long]
    lib.hop_rigid_stance.restype = ctypes.c_int
    members, idx = ctypes.POINTER(layout.HopMember), ctypes.POINTER(ctypes.c_int)
    lib.hop_fleet_step.argtypes = [members, idx, ctypes.c_int, ctypes.c_int]
    lib.hop_fleet_step.restype = None
    lib.hop_fleet_observe.argtypes = [members, idx, ctypes.c_int]
    lib.hop_fleet_observe.restype = None
    return lib
