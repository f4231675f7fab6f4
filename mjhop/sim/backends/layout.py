"""The structs and stepping codes the simulator shares with its C core, declared once.

The ctypes structures below are the declaration: :func:`header` writes them as the C header
``_core_layout.h`` that ``mjhop/sim/backends/_core.c`` is compiled with
(``mjhop.sim.backends.build``), so the C structs
cannot drift from these. At load, the core's own ``sizeof`` of each struct is checked against
ctypes' (:func:`check`), which would catch a compiler that lays them out otherwise. The Python
backend uses the same structures, so both backends share the state a snapshot copies.
"""

from __future__ import annotations

import ctypes
from enum import IntEnum
from typing import Any

_DOUBLE, _INT, _LONG, _PTR = ctypes.c_double, ctypes.c_int, ctypes.c_long, ctypes.c_void_p
_CHAR = ctypes.c_char


def _fields(ctype: Any, names: str) -> list[tuple[str, Any]]:
    return [(name, ctype) for name in names.split()]


class HopConst(ctypes.Structure):
    """Constants of one simulator: the gains of eqs. (11)-(17), geometry, the event policy's
    thresholds (:mod:`mjhop.sim.policy`), the ground height h, MuJoCo ids."""

    _fields_ = (
        _fields(_DOUBLE, "D_B D_C P D P_Pi E0 P_E P_r D_r")
        + _fields(_DOUBLE, "mass tip_radius liftoff_guard rebound_window slip_end_margin")
        + _fields(_DOUBLE, "hip_min max_airborne airborne_height omega_max ground")
        + _fields(_DOUBLE, "dt touchdown_target")
        + _fields(_INT, "root site_B site_C site_D check_every ring_cap spec law_enabled")
        + _fields(_INT, "bisections")
    )


class HopState(ctypes.Structure):
    """The per-step event state: phase, K_v, touchdown arming, trackers, the extra torques,
    and ``controls_changed`` (the caller changed the torques or the state since the last
    step)."""

    _fields_ = (
        _fields(_INT, "phase armed soft_lost flip")
        + _fields(_LONG, "n_steps n_split")
        + _fields(_DOUBLE, "K_v t_touchdown x_A_td th1_td toe_apex com_apex rebound")
        + _fields(_DOUBLE, "penetration slip_old_max t_soft_lost t_step")
        + _fields(_INT, "ring_head ring_len")
        + [("extra", _DOUBLE * 3)]
        + _fields(_INT, "controls_changed")
    )

    def copy(self) -> HopState:
        """A copy of the state.

        Returns
        -------
        HopState
            An independent copy of the structure's bytes.
        """
        return HopState.from_buffer_copy(self)


class HopSampler(ctypes.Structure):
    """A state sampler on the time grid t0 + k / rate and its row buffer (:class:`Sampler`), with
    the pointers the C core steps on: model, data, hop_const, hop_state, the two saved pre-step
    states, the slip ring (times, slips), the rows, and the probe data. ``pending``: the last
    row still lacks its derived quantities (see ``_core.c``)."""

    _fields_ = (
        _fields(_PTR, "m d c s bufs ring_t ring_s rows probe")
        + _fields(_DOUBLE, "rate half t0 due due_prev")
        + _fields(_LONG, "k k_prev")
        + _fields(_INT, "row_len cap n_rows pending")
    )


class HopRigid(ctypes.Structure):
    """The rigid-contact stance of one simulator (``mjhop/sim/backends/_rigid.c``,
    :mod:`mjhop.sim.rigid`): the pinned twin's model and data and its saved pre-step state;
    the friction coefficient mu of the MJCF's tiptoe pair and the load fraction of the slip
    test; the pin's x_A, the stance's peak lambda_z and required friction so far; the impulse
    (Lambda_x, Lambda_z) of the last impact or the reaction (lambda_x, lambda_z) of the last
    slip; x_G at the last lift-off; the stance's steps since the touchdown, the fall checks'
    cadence (steps), the twin's site ids of B, C, D; and ``halt``, the :class:`Halt` of the
    last ``SLIP`` or ``UNSTABLE`` stop."""

    _fields_ = (
        _fields(_PTR, "m d start")
        + _fields(_DOUBLE, "friction load_fraction x_A lambda_z_peak required_friction")
        + _fields(_DOUBLE, "lambda_x lambda_z x_G")
        + _fields(_LONG, "k")
        + _fields(_INT, "check_every site_B site_C site_D halt")
    )


class HopMember(ctypes.Structure):
    """One hopper of a fleet (``mjhop/sim/backends/_fleet.c``): the pointers its core steps on
    (model, data, hop_const, hop_state, the saved pre-step states, the slip ring), a scratch
    data for the observed kinematics, its row of the fleet's float64 ``io`` array (the columns
    of :class:`IO`: a fleet call's inputs and outputs, so that Python reads and writes them as
    NumPy columns), the contact mode, and the last MuJoCo warning of its last run; a rigid
    member's :class:`HopRigid` (``rigid``, NULL for the soft contact)."""

    _fields_ = (
        _fields(_PTR, "m d c s bufs ring_t ring_s scratch io rigid")
        + _fields(_INT, "contact warned")
        + [("warning", _CHAR * 248)]
    )


class IO(IntEnum):
    """The columns of a fleet member's ``io`` row. Inputs: the action and its torque scale
    (three each), the pause time, whether to apply the action, the event budget. Outputs: the
    stop code, the events so far, and the state observed at the stop: q, qdot (six each), phase,
    K_v, time, and on the scratch data x_G, xdot_G, z_G and the hip D's height; and which thread
    ran the member (0: the calling one), which shows whether the threads shared the work."""

    ACTION = 0
    SCALE = 3
    T_PAUSE = 6
    SET_ACTION = 7
    MAX_EVENTS = 8
    N_EVENTS = 9
    CODE = 10
    QPOS = 11
    QVEL = 17
    PHASE = 23
    K_V = 24
    TIME = 25
    X_G = 26
    XDOT_G = 27
    Z_G = 28
    HIP_Z = 29
    THREAD = 30
    SIZE = 31


#: The contact modes of a fleet member (``HopMember.contact``): MuJoCo's soft contact, the
#: paper's rigid one (:mod:`mjhop.sim.rigid`).
CONTACT_MODES = {"soft": 0, "ideal": 1}


class Code(IntEnum):
    """What a stepping loop stopped at (returned by ``advance`` of both backends)."""

    RUNNING = 0
    TOUCHDOWN = 1
    LIFTOFF = 2
    HEALTH = 3  # the periodic check wants a look: a fall or an instability
    SPLIT = 4
    AIRBORNE = 5
    LIFTOFF_HERE = 6  # a lift-off at the start of the step just taken
    STRIDE = 7  # (fleet) a lift-off landed: the stride is Python's to close
    NO_PROGRESS = 8  # (fleet) the env step's event budget is spent
    SLIP = 9  # (rigid) the impulse or the stance force left the friction cone: HopRigid.halt
    UNSTABLE = 10  # (rigid) a non-finite or unstable stance: HopRigid.halt says which


class Halt(IntEnum):
    """Why a rigid stance stopped with ``Code.SLIP`` or ``Code.UNSTABLE`` (``HopRigid.halt``)."""

    NONE = 0
    IMPACT_SLIP = 1  # |Lambda_x| > mu Lambda_z at the impact
    STANCE_SLIP = 2  # |lambda_x| > mu lambda_z in the loaded stance
    NONFINITE = 3  # a non-finite velocity after a stance step
    WARNING = 4  # MuJoCo warned in the twin
    NONFINITE_TIME = 5  # a non-finite time at the lift-off


STRUCTS: dict[str, type[ctypes.Structure]] = {
    "hop_const": HopConst,
    "hop_state": HopState,
    "hop_sampler": HopSampler,
    "hop_member": HopMember,
    "hop_rigid": HopRigid,
}

_C_TYPES = {_DOUBLE: "double", _INT: "int", _LONG: "long", _PTR: "void*", _CHAR: "char"}


def _c_field(name: str, ctype: Any) -> str:
    if hasattr(ctype, "_length_"):
        return f"  {_C_TYPES[ctype._type_]} {name}[{ctype._length_}];"
    return f"  {_C_TYPES[ctype]} {name};"


def header() -> str:
    """The C declarations of :data:`STRUCTS`, :class:`Code`, :class:`IO` and :class:`Halt`,
    for ``_core.c``, ``_rigid.c`` and ``_fleet.c``.

    Returns
    -------
    str
        The text of ``_core_layout.h``.
    """
    lines = [
        "/* Generated by mjhop.sim.backends.layout.header(): edit the ctypes structures there. */"
    ]
    for cname, struct in STRUCTS.items():
        fields = [_c_field(f[0], f[1]) for f in struct._fields_]
        lines += ["typedef struct {", *fields, f"}} {cname};"]
    codes = ", ".join(f"{c.name} = {c.value}" for c in Code)
    lines.append(f"enum {{ {codes} }};")
    columns = ", ".join(f"IO_{c.name} = {c.value}" for c in IO)
    lines.append(f"enum {{ {columns} }};")
    halts = ", ".join(f"HALT_{c.name} = {c.value}" for c in Halt)
    lines.append(f"enum {{ {halts} }};")
    return "\n".join(lines) + "\n"


def check(lib: ctypes.CDLL) -> None:
    """Raise if the compiled core's struct sizes differ from ctypes' (a layout mismatch).

    Parameters
    ----------
    lib
        The loaded core (its ``hop_sizeof``).

    Raises
    ------
    ImportError
        If a struct's size in C differs from its ctypes size.
    """
    lib.hop_sizeof.argtypes = [ctypes.c_int]
    lib.hop_sizeof.restype = ctypes.c_long
    for i, (cname, struct) in enumerate(STRUCTS.items()):
        size = lib.hop_sizeof(i)
        if size != ctypes.sizeof(struct):
            raise ImportError(
                f"the C core's {cname} is {size} bytes, ctypes' {ctypes.sizeof(struct)}: "
                "rebuild it (delete the cache, see mjhop.sim.backends.build)"
            )
