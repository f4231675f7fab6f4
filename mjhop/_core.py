"""Build and load the C stepping core (``_core.c``) with ctypes.

The core is compiled once per (source, MuJoCo version) against the headers and the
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
from importlib.resources import as_file, files
from pathlib import Path

import mujoco

#: The C source, package data of ``mjhop`` (compiled from where it is installed).
SOURCE = files("mjhop").joinpath("_core.c")


class HopConst(ctypes.Structure):
    """Constants of one simulator: gains, geometry, thresholds (mirrors ``hop_const``)."""

    _fields_ = [
        (name, ctypes.c_double)
        for name in (
            "D_B", "D_C", "P", "D", "P_Pi", "E0", "P_E", "P_r", "D_r", "mass", "tip_radius",
            "liftoff_guard", "rebound_window", "slip_end_margin", "hip_min", "max_airborne",
            "airborne_height", "omega_max", "ground",
        )
    ] + [
        (name, ctypes.c_int)
        for name in (
            "root", "site_B", "site_C", "site_D", "check_every", "ring_cap", "spec",
            "law_enabled",
        )
    ]  # fmt: skip


class HopState(ctypes.Structure):
    """The per-step event state: phase, K_v, touchdown arming, trackers (``hop_state``)."""

    _fields_ = [  # type: ignore[assignment]
        ("phase", ctypes.c_int),
        ("armed", ctypes.c_int),
        ("soft_lost", ctypes.c_int),
        ("flip", ctypes.c_int),
        ("n_steps", ctypes.c_long),
        ("n_split", ctypes.c_long),
    ] + [
        (name, ctypes.c_double)
        for name in (
            "K_v", "t_touchdown", "x_A_td", "th1_td", "toe_apex", "com_apex", "rebound",
            "penetration", "slip_old_max", "t_soft_lost", "t_step",
        )
    ] + [
        ("ring_head", ctypes.c_int),
        ("ring_len", ctypes.c_int),
        ("extra", ctypes.c_double * 3),
        ("controls_changed", ctypes.c_int),
    ]  # fmt: skip

    def copy(self) -> HopState:
        return HopState.from_buffer_copy(self)


class HopSampler(ctypes.Structure):
    """A state sampler on a time grid and its row buffer (mirrors ``hop_sampler``)."""

    _fields_ = [  # type: ignore[assignment]
        (name, ctypes.c_void_p)
        for name in (
            "m", "d", "c", "s", "bufs", "ring_t", "ring_s", "rows", "probe",
        )
    ] + [
        ("rate", ctypes.c_double),
        ("half", ctypes.c_double),
        ("due", ctypes.c_double),
        ("due_prev", ctypes.c_double),
        ("k", ctypes.c_long),
        ("k_prev", ctypes.c_long),
        ("row_len", ctypes.c_int),
        ("cap", ctypes.c_int),
        ("n_rows", ctypes.c_int),
    ]  # fmt: skip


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
        with as_file(SOURCE) as source:
            cmd = [
                cc, "-O2", "-ffp-contract=off", "-fPIC", "-shared", f"-I{include}", str(source),
                "-o", tmp, str(lib), f"-Wl,-rpath,{lib.parent}",
            ]  # fmt: skip
            subprocess.run(cmd, check=True, capture_output=True, text=True)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@cache
def load() -> ctypes.CDLL | None:
    """The compiled core, building it if needed; ``None`` if it cannot be built here."""
    if os.environ.get("MJHOP_BACKEND") == "python":
        return None
    key = hashlib.sha256(SOURCE.read_bytes() + mujoco.__version__.encode()).hexdigest()[:16]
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
    p = ctypes.c_void_p
    dp = ctypes.POINTER(ctypes.c_double)
    const, state = ctypes.POINTER(HopConst), ctypes.POINTER(HopState)
    lib.hop_advance.argtypes = [p, p, const, state, dp, dp, dp, ctypes.c_double, ctypes.c_long]
    lib.hop_advance.restype = ctypes.c_int
    lib.hop_advance_sampled.argtypes = [p, ctypes.c_double, ctypes.c_long]
    lib.hop_advance_sampled.restype = ctypes.c_int
    lib.hop_sample_due.argtypes = [p]
    lib.hop_sample_due.restype = None
    lib.hop_rigid_normal_force.argtypes = [p, p]
    lib.hop_rigid_normal_force.restype = ctypes.c_double
    for name in ("hop_controlled_step", "hop_torques"):
        getattr(lib, name).argtypes = [p, p, const, state]
        getattr(lib, name).restype = None
    return lib
