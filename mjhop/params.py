"""Mechanical parameters, controller gains and the paper's three cases.

The MJCF (``assets/hopper.xml``, package data found by :func:`asset`) is the single source of
the mechanical numbers (Sec. 2.1):
:class:`HopperParams` reads them back from a compiled :class:`mujoco.MjModel` and validates
them. :class:`Gains` holds the control gains of eqs. (11)-(17) and (22). :data:`CASES` are the
forward (A), on-the-spot (B) and backward (C) hopping of Sec. 4.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Container, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from importlib.resources import files
from pathlib import Path
from typing import Any, TypeVar

import mujoco
import numpy as np

from mjhop import mjwarn
from mjhop.files import write_text
from mjhop.messages import first_line, plain

#: Joint names in qpos order: q = [x_A, z_A, th1, th12, th23, th_r] (Sec. 2.1).
JOINTS = ("x_A", "z_A", "th1", "th12", "th23", "th_r")
#: Bodies of the chain: foot (1), shank (2), thigh (3), reaction wheel (r).
BODIES = ("foot", "shank", "thigh", "wheel")
#: Torque motors on th12, th23, th_r: M_B, M_C, M_D.
ACTUATORS = ("M_B", "M_C", "M_D")
#: Points of Fig. 1: tiptoe, ankle, knee, hip.
SITES = ("A", "B", "C", "D")
TIPTOE_GEOM = "tiptoe"

#: Length of the augmented state x_hat = [q, qdot, K_v] (eq. 23): n_hat = 2 n + 1.
N_Q = 6
N_HAT = 2 * N_Q + 1

#: Speeds v_d (m/s) over which the default gains give a stable gait: the MuJoCo sweep's stable
#: range (`mjhop-analyse sweep --speeds=-0.8:0.8:17 --model both`: orbit_stable from -0.6625
#: to +0.6625 on both models, edges bisected to 0.02 m/s) rounded inwards to
#: 0.05 m/s. Beyond it the controlled multiplier leaves the unit circle (|mu| 1.02 at +-0.7);
#: towards its ends it nears 1 (0.96 at -0.6), so the speed loop converges slowly there.
#: tests/analysis/floquet/test_floquet_mujoco.py keeps this and the sweep consistent.
SUPPORTED_SPEEDS = (-0.65, 0.65)


class ModelError(ValueError):
    """The MJCF is missing, malformed, or not the hopper this package expects."""


def asset(name: str) -> Path:
    """The data file ``name`` of the package ``mjhop.assets``: the source tree's ``assets/``,
    mapped there by an editable install and shipped in the wheel; found by importlib.resources.

    Parameters
    ----------
    name
        The file's name in ``assets/`` (e.g. ``"hopper.xml"``).

    Returns
    -------
    Path
        The file on disk.

    Raises
    ------
    ModelError
        If the package data is not a file on disk (a zipped install).
    """
    resource = files("mjhop.assets").joinpath(name)
    if not isinstance(resource, Path):  # a zipped install: MuJoCo and the writers need a file
        raise ModelError(f"package data {name} is not a file on disk ({resource})")
    return resource


MODEL_XML = asset("hopper.xml")


@dataclass(frozen=True)
class HopperParams:
    """Mechanical parameters of Sec. 2.1, as compiled by MuJoCo from the MJCF.

    Masses in kg, lengths in m, inertias (about each segment's centre of mass, or about D for
    the wheel) in kg m^2, spring stiffness in N m/rad, spring rest angles in rad, g in m/s^2.

    Attributes
    ----------
    m1
        Mass of the foot (segment 1, A to B).
    m2
        Mass of the shank (segment 2, B to C).
    m3
        Mass of the thigh (segment 3, C to D).
    m_r
        Mass of the upper body, the reaction wheel at the hip D.
    l1
        Length of the foot, A to B.
    l2
        Length of the shank, B to C.
    l3
        Length of the thigh, C to D.
    J1
        Inertia of the foot about its centre of mass.
    J2
        Inertia of the shank about its centre of mass.
    J3
        Inertia of the thigh about its centre of mass.
    J_r
        Inertia of the reaction wheel about D.
    c1
        Distance from A to the foot's centre of mass.
    c2
        Distance from B to the shank's centre of mass.
    c3
        Distance from C to the thigh's centre of mass.
    k_B
        Stiffness of the ankle spring on th12.
    k_C
        Stiffness of the knee spring on th23.
    alpha12
        Rest angle of the ankle spring (th12).
    alpha23
        Rest angle of the knee spring (th23).
    g
        Gravitational acceleration (downwards).
    tip_radius
        Radius of the tiptoe sphere (m).

    Raises
    ------
    ModelError
        If a value is not finite, or (all but ``alpha12`` and ``alpha23``) not positive.
    """

    m1: float
    m2: float
    m3: float
    m_r: float
    l1: float
    l2: float
    l3: float
    J1: float
    J2: float
    J3: float
    J_r: float
    c1: float
    c2: float
    c3: float
    k_B: float
    k_C: float
    alpha12: float
    alpha23: float
    g: float
    tip_radius: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            ok = math.isfinite(value) and (value > 0 or f.name in ("alpha12", "alpha23"))
            if not ok:
                raise ModelError(
                    f"nonphysical parameter {f.name}={plain(value)}: must be finite"
                    + ("" if f.name.startswith("alpha") else " and positive")
                )

    @property
    def mass(self) -> float:
        """Total mass M (kg)."""
        return self.m1 + self.m2 + self.m3 + self.m_r

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> HopperParams:
        """Read and validate the parameters from a compiled hopper model.

        Parameters
        ----------
        model
            The compiled hopper (the joints, bodies and tiptoe geom of :func:`check_structure`).

        Returns
        -------
        HopperParams
            The model's mechanical parameters.

        Raises
        ------
        ModelError
            If the model lacks a part of the hopper, or a parameter is nonphysical.
        """
        check_structure(model)
        bid = {b: _id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in BODIES}
        jid = {j: _id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINTS}
        mass = {b: float(model.body_mass[i]) for b, i in bid.items()}
        inertia_y = {b: float(model.body_inertia[i, 1]) for b, i in bid.items()}
        com_x = {b: float(model.body_ipos[i, 0]) for b, i in bid.items()}
        child_x = {b: float(model.body_pos[bid[c], 0]) for b, c in zip(BODIES, BODIES[1:])}
        tip = _id(model, mujoco.mjtObj.mjOBJ_GEOM, TIPTOE_GEOM)
        return cls(
            m1=mass["foot"],
            m2=mass["shank"],
            m3=mass["thigh"],
            m_r=mass["wheel"],
            l1=child_x["foot"],
            l2=child_x["shank"],
            l3=child_x["thigh"],
            J1=inertia_y["foot"],
            J2=inertia_y["shank"],
            J3=inertia_y["thigh"],
            J_r=inertia_y["wheel"],
            c1=com_x["foot"],
            c2=com_x["shank"],
            c3=com_x["thigh"],
            k_B=float(model.jnt_stiffness[jid["th12"]]),
            k_C=float(model.jnt_stiffness[jid["th23"]]),
            alpha12=float(model.qpos_spring[model.jnt_qposadr[jid["th12"]]]),
            alpha23=float(model.qpos_spring[model.jnt_qposadr[jid["th23"]]]),
            g=float(-model.opt.gravity[2]),
            tip_radius=float(model.geom_size[tip, 0]),
        )


@dataclass(frozen=True)
class Gains:
    """Controller gains, SI units (eqs. 11-17 and 22); the defaults hop stably.

    Parameters
    ----------
    D_B
        Flight damper of the ankle joint (11), N m s/rad.
    D_C
        Flight damper of the knee joint (12), N m s/rad.
    P
        Proportional gain of the tiptoe placement PD (13), N m/m.
    D
        Derivative gain of the tiptoe placement PD (13), N m s/m.
    P_Pi
        Angular-momentum gain of x_Delta (14), m per kg m^2/s.
    E0
        Target energy (15)-(16), J.
    P_E
        Energy gain, N m/J.
    P_r
        Wheel spring (17), N m/rad.
    D_r
        Wheel damper (17), N m s/rad.
    P_sigma
        Speed-loop gain (22), dimensionless (K_v and sigma are both lengths).

    Raises
    ------
    ValueError
        If a gain is not a finite number.
    """

    D_B: float = 3.0
    D_C: float = 10.0
    P: float = 1000.0
    D: float = 60.0
    P_Pi: float = 0.003
    #: The paper's E_0 is "arbitrarily chosen in the stable range" (Sec. 2.3): here the energy of
    #: the standing drop (at rest, springs unstretched: its gravity potential, zero at the
    #: ground level of A, 667.2775 J for the MJCF's masses) plus 20 J, rounded to 0.1 mJ.
    #: tests/test_params.py recomputes it from the MJCF.
    E0: float = 687.2775
    P_E: float = 10.0
    P_r: float = 100.0
    D_r: float = 20.0
    P_sigma: float = 0.2

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"gain {f.name}={plain(value)} must be a finite number")

    def with_(self, **changes: float) -> Gains:
        """A copy with some gains changed; unknown names are an error naming them.

        Parameters
        ----------
        **changes
            New values of gains, by name.

        Returns
        -------
        Gains
            The copy.

        Raises
        ------
        ValueError
            If a name is not a gain (or a value not a finite number).
        """
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown gain(s) {unknown}; known gains: {sorted(known)}")
        return replace(self, **{k: float(v) for k, v in changes.items()})

    def as_dict(self) -> dict[str, float]:
        """The gains by name.

        Returns
        -------
        dict[str, float]
            Every gain, in field order.
        """
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    def write(self, path: str | Path, note: Mapping[str, Any] | None = None) -> None:
        """Write the gains file (schema: :func:`load_gains`) atomically: under a temporary
        name in the same directory, renamed when complete.

        Parameters
        ----------
        path
            The gains file to write (JSON).
        note
            Free-form provenance (JSON-serialisable), kept under ``"note"`` and ignored by the
            loader; None: no note.
        """
        doc: dict[str, Any] = {"kind": GAINS_KIND, "version": GAINS_VERSION,
                               "units": dict(GAIN_UNITS), "gains": self.as_dict()}  # fmt: skip
        if note is not None:
            doc["note"] = dict(note)
        write_text(path, json.dumps(doc, indent=2) + "\n")


@dataclass(frozen=True)
class Case:
    """One of the paper's hopping cases (Sec. 4): its name and target speed v_d (m/s).

    Attributes
    ----------
    name
        The case's letter: ``"A"``, ``"B"`` or ``"C"``.
    v_d
        Target speed (m/s).
    title
        What the case is, in words (e.g. ``"forward hopping"``).
    """

    name: str
    v_d: float
    title: str


CASES: dict[str, Case] = {
    "A": Case("A", 0.5, "forward hopping"),
    "B": Case("B", 0.0, "hopping on the spot"),
    "C": Case("C", -0.3, "backward hopping"),
}


def get_case(name: str) -> Case:
    """The case by name, or an error naming the allowed ones.

    Parameters
    ----------
    name
        A key of :data:`CASES`: ``"A"``, ``"B"`` or ``"C"``.

    Returns
    -------
    Case
        The case.

    Raises
    ------
    ValueError
        If ``name`` is not a case.
    """
    try:
        return CASES[name]
    except KeyError:
        raise ValueError(f"unknown case {name!r}; choose one of {sorted(CASES)}") from None


#: The MJCF keyframe of the standing drop: at rest, z_A = 0.05 m, th1 = 129 deg, the springs
#: unstretched, x_A such that x_G = 0.
DROP_KEY = "standing_drop"


@functools.cache
def drop_pose() -> tuple[float, float]:
    """z_A and th1 of the standing drop, from the package MJCF's keyframe :data:`DROP_KEY`.

    Returns
    -------
    tuple[float, float]
        ``(z_A, th1)``: the tiptoe height (m) and the foot angle (rad).
    """
    q = load_model().key(DROP_KEY).qpos
    return float(q[1]), float(q[2])


def standing_drop(p: HopperParams) -> np.ndarray:
    """The standing-drop state x_hat = [q, qdot, K_v] with x_A chosen so that x_G = 0.

    At rest, z_A and th1 from the keyframe (:func:`drop_pose`), the springs unstretched
    (th12 = alpha12, th23 = alpha23: ``p``'s, which ``--set`` may change), th_r = 0, K_v = 0.

    Parameters
    ----------
    p
        The mechanical parameters (masses, lengths and spring rest angles).

    Returns
    -------
    numpy.ndarray
        x_hat, shape (13,).
    """
    z_A, th1 = drop_pose()
    q = np.array([0.0, z_A, th1, p.alpha12, p.alpha23, 0.0])
    x_hat = np.zeros(N_HAT)
    x_hat[:N_Q] = q
    x_hat[0] = -com_offset_x(p, q)
    return x_hat


def com_offset_x(p: HopperParams, q: np.ndarray) -> float:
    """x_G - x_A for the rod chain at configuration q (Fig. 1 geometry).

    Parameters
    ----------
    p
        The mechanical parameters (masses, lengths, centres of mass).
    q
        The configuration ``[x_A, z_A, th1, th12, th23, th_r]``, shape (6,) (m, rad).

    Returns
    -------
    float
        The horizontal offset of the centre of mass G from the tiptoe A (m).
    """
    phi1 = q[2]
    phi2 = phi1 + q[3]
    phi3 = phi2 + q[4]
    b = p.l1 * math.cos(phi1)
    c = b + p.l2 * math.cos(phi2)
    d = c + p.l3 * math.cos(phi3)
    moment = (
        p.m1 * p.c1 * math.cos(phi1)
        + p.m2 * (b + p.c2 * math.cos(phi2))
        + p.m3 * (c + p.c3 * math.cos(phi3))
        + p.m_r * d
    )
    return moment / p.mass


#: An MJCF source: a file (``str`` or ``Path``; ``None``, the package's) or the text of one.
MjcfSource = str | Path | bytes | None


def load_model(xml: MjcfSource = None, name: str = "hopper.xml") -> mujoco.MjModel:
    """Compile the hopper MJCF and check it (:func:`check_structure`, :func:`check_physics`).

    Parameters
    ----------
    xml
        A file (default None: the package's ``assets/hopper.xml``) or the bytes of one (e.g. a
        log's attachment).
    name
        The name of MJCF bytes in errors.

    Returns
    -------
    mujoco.MjModel
        The compiled model.

    Raises
    ------
    ModelError
        One line, for every failure: a missing or unreadable file, malformed MJCF, a MuJoCo
        warning, a part of the hopper missing, or a nonphysical time step, mass or inertia.
    """
    model = _parsed(xml, name, mujoco.MjModel.from_xml_path, mujoco.MjModel.from_xml_string)
    check_structure(model)
    check_physics(model, name if isinstance(xml, bytes) else str(xml or MODEL_XML))
    return model


def load_spec(xml: MjcfSource = None, name: str = "hopper.xml") -> mujoco.MjSpec:
    """The hopper MJCF as an editable :class:`mujoco.MjSpec`, after the checks of
    :func:`load_model`.

    Parameters
    ----------
    xml
        A file (default None: the package's ``assets/hopper.xml``) or the bytes of one.
    name
        The name of MJCF bytes in errors.

    Returns
    -------
    mujoco.MjSpec
        The parsed specification.

    Raises
    ------
    ModelError
        For every failure of :func:`load_model`.
    """
    load_model(xml, name)
    return _parsed(xml, name, mujoco.MjSpec.from_file, mujoco.MjSpec.from_string)


def _parsed(xml: MjcfSource, name: str, from_path: Any, from_text: Any) -> Any:
    """``from_path(file)`` or ``from_text(text)`` with the errors of :func:`load_model`."""
    if isinstance(xml, bytes):
        try:
            text = xml.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ModelError(
                f"MJCF {name} is not UTF-8 text (byte 0x{xml[exc.start]:02x} at offset "
                f"{exc.start}); save it as UTF-8"
            ) from None
        return _compiled(lambda: from_text(text), name)
    path = Path(xml) if xml is not None else MODEL_XML
    if not path.is_file():
        raise ModelError(f"MJCF file not found: {path}")
    return _compiled(lambda: from_path(str(path)), str(path))


def _compiled(compile: Callable[[], T], name: str) -> T:
    """``compile()`` inside MuJoCo's warning capture (no text on stdout, no MUJOCO_LOG.TXT): an
    error or a warning of the compiler (``XML contains a 'NaN'``) is one ModelError line."""
    warnings: list[str] = []
    try:
        with mjwarn.captured(warnings):
            result = compile()
    except ValueError as exc:
        raise ModelError(f"malformed MJCF {name}: {first_line(exc)}") from None
    if warnings:
        raise ModelError(
            f"malformed MJCF {name}: MuJoCo warns: {warnings[0].strip().splitlines()[0]}"
        )
    return result


def torque_limits(model: mujoco.MjModel) -> tuple[float, float, float]:
    """The largest torque magnitude (N m) each motor (M_B, M_C, M_D) of ``model`` applies; inf
    where its limit is lifted (``ctrllimited`` off).

    Parameters
    ----------
    model
        The compiled hopper.

    Returns
    -------
    tuple[float, float, float]
        The limits of M_B, M_C and M_D (N m).
    """
    lim = [
        float(model.actuator_ctrlrange[i, 1]) if model.actuator_ctrllimited[i] else math.inf
        for i in range(3)
    ]
    return (lim[0], lim[1], lim[2])


def check_structure(model: mujoco.MjModel) -> None:
    """Raise :class:`ModelError` naming the first joint/body/site/actuator the hopper lacks.

    Parameters
    ----------
    model
        The compiled model.

    Raises
    ------
    ModelError
        If the model lacks a joint, body, site, actuator or the tiptoe geom of the hopper, or
        its joints are not exactly :data:`JOINTS` in this order.
    """
    wanted: list[tuple[Any, tuple[str, ...], str]] = [
        (mujoco.mjtObj.mjOBJ_JOINT, JOINTS, "joint"),
        (mujoco.mjtObj.mjOBJ_BODY, BODIES, "body"),
        (mujoco.mjtObj.mjOBJ_SITE, SITES, "site"),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, ACTUATORS, "actuator"),
        (mujoco.mjtObj.mjOBJ_GEOM, (TIPTOE_GEOM,), "geom"),
    ]
    for obj, names, kind in wanted:
        for name in names:
            if mujoco.mj_name2id(model, obj, name) < 0:
                raise ModelError(f"MJCF lacks required {kind} {name!r}")
    order = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    if tuple(order) != JOINTS or model.nq != N_Q or model.nv != N_Q:
        raise ModelError(f"MJCF joints must be exactly {list(JOINTS)} in this order, got {order}")


#: The time steps the simulator takes, s: event location and the flush/sample grids need a
#: step well under a stance (~0.1 s); below 1e-7 s a stride takes 1e6+ steps.
TIMESTEP_RANGE = (1e-7, 1e-2)
#: Bound on every body's mass (kg) and principal inertia (kg m^2): the hopper's are 1-7 kg and
#: under 0.2 kg m^2; far beyond, MuJoCo's mass matrix is singular in double precision.
MAX_MASS = 1e4


def check_physics(model: mujoco.MjModel, name: str = "hopper.xml") -> None:
    """Raise :class:`ModelError` (one line naming the value and what is allowed) for a time
    step, mass or inertia the simulator cannot take, then evaluate the model once at its
    initial pose inside MuJoCo's warning capture: a warning there is an error too.

    Parameters
    ----------
    model
        The compiled model.
    name
        The MJCF's name in errors.

    Raises
    ------
    ModelError
        If the time step is outside :data:`TIMESTEP_RANGE`, a body's mass or inertia is not
        finite or outside 0 .. :data:`MAX_MASS`, or MuJoCo warns at the initial pose.
    """
    dt = float(model.opt.timestep)
    lo, hi = TIMESTEP_RANGE
    if not (math.isfinite(dt) and lo <= dt <= hi):
        raise ModelError(f"MJCF {name}: timestep={dt!r} s must be within {lo:g} .. {hi:g} s")
    for kind, values in (("mass", model.body_mass[1:]), ("inertia", model.body_inertia[1:])):
        bad = [float(v) for v in np.ravel(values) if not (math.isfinite(v) and 0 <= v <= MAX_MASS)]
        if bad:
            raise ModelError(
                f"MJCF {name}: body {kind} {bad[0]!r} must be finite, >= 0 and <= {MAX_MASS:g}"
            )
    warnings: list[str] = []
    with mjwarn.captured(warnings):
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
    if warnings:
        raise ModelError(f"MJCF {name}: MuJoCo warns: {warnings[0].strip().splitlines()[0]}")


def _id(model: mujoco.MjModel, obj: Any, name: str) -> int:
    return int(mujoco.mj_name2id(model, obj, name))


# ------------------------------------------------------------------ NAME=VALUE overrides
#: Controller gains by name (the fields of :class:`Gains`).
GAIN_NAMES = tuple(f.name for f in fields(Gains))
#: Model parameters an override may change: the ankle and knee springs of the MJCF (stiffness
#: of th12 and th23, N m/rad, and their rest angles, rad), patched into the compiled model.
SPRING_NAMES = ("k_B", "k_C", "alpha12", "alpha23")
#: Every name an override may set.
SETTABLE = GAIN_NAMES + SPRING_NAMES
#: The MJCF joint of each spring parameter.
SPRING_JOINT = {"k_B": "th12", "k_C": "th23", "alpha12": "th12", "alpha23": "th23"}


class SettingError(ValueError):
    """An override with an unknown name or a nonphysical value (the message is one line)."""


def _allowed(name: str) -> tuple[str, Any]:
    """What ``name`` allows, as words and as a predicate."""
    if name in ("alpha12", "alpha23"):
        return "in (-pi, pi) rad", lambda v: -math.pi < v < math.pi
    if name in ("E0", "k_B", "k_C"):
        return "> 0", lambda v: v > 0
    return ">= 0", lambda v: v >= 0


def check_setting(name: str, value: float) -> float:
    """``value`` as a float if ``name`` is settable and the value physical, else SettingError.

    Gains are dampers, stiffnesses and loop gains: >= 0 (E0, the target energy: > 0); spring
    stiffnesses > 0; spring rest angles within (-pi, pi).

    Parameters
    ----------
    name
        A gain or spring parameter (:data:`SETTABLE`).
    value
        Its value (SI units, rad for the rest angles).

    Returns
    -------
    float
        The value.

    Raises
    ------
    SettingError
        If ``name`` is not settable, or ``value`` is not a finite number in its range.
    """
    if name not in SETTABLE:
        raise SettingError(f"unknown parameter {name!r}; known: {', '.join(SETTABLE)}")
    words, ok = _allowed(name)
    if not (isinstance(value, (int, float)) and math.isfinite(value) and ok(value)):
        raise SettingError(f"nonphysical {name}={plain(value)}: must be finite and {words}")
    return float(value)


def split_setting(item: str, seen: Container[str], form: str = "NAME=VALUE") -> tuple[str, str]:
    """A ``--set`` item ``NAME=TEXT`` -> (name, text).

    Parameters
    ----------
    item
        The item as typed.
    seen
        The names already given.
    form
        What is allowed, for the error message.

    Returns
    -------
    tuple[str, str]
        The name (stripped) and the text after ``=``.

    Raises
    ------
    SettingError
        Naming the item, if it is malformed or its name is already in ``seen``.
    """
    name, sep, text = item.partition("=")
    name = name.strip()
    if not sep or not name or not text.strip():
        raise SettingError(f"malformed --set {item!r}: use {form}")
    if name in seen:
        raise SettingError(f"parameter {name!r} given twice in --set")
    return name, text


def parse_settings(items: Sequence[str]) -> dict[str, float]:
    """``NAME=VALUE`` items -> {name: value}, each checked by :func:`check_setting`.

    Parameters
    ----------
    items
        The ``--set`` items.

    Returns
    -------
    dict[str, float]
        The values by name.

    Raises
    ------
    SettingError
        If an item is malformed, its name is given twice or unknown, or its value is not a
        physical number.
    """
    out: dict[str, float] = {}
    for item in items:
        name, text = split_setting(item, out)
        try:
            value = float(text)
        except ValueError:
            raise SettingError(f"malformed --set {item!r}: VALUE must be a number") from None
        out[name] = check_setting(name, value)
    return out


def apply_gains(gains: Gains, settings: Mapping[str, float]) -> Gains:
    """``gains`` with the settings that name gains applied.

    Parameters
    ----------
    gains
        The gains to start from.
    settings
        Overrides by name; those that are not gains are ignored.

    Returns
    -------
    Gains
        The changed copy.
    """
    return gains.with_(**{k: v for k, v in settings.items() if k in GAIN_NAMES})


def spring_settings(settings: Mapping[str, float]) -> dict[str, float]:
    """The settings that name model parameters (:data:`SPRING_NAMES`).

    Parameters
    ----------
    settings
        Overrides by name.

    Returns
    -------
    dict[str, float]
        The spring settings, each checked by :func:`check_setting`.
    """
    return {k: check_setting(k, v) for k, v in settings.items() if k in SPRING_NAMES}


def apply_params(params: HopperParams, settings: Mapping[str, float]) -> HopperParams:
    """``params`` with the spring settings applied (the reference model's parameters).

    Parameters
    ----------
    params
        The mechanical parameters to start from.
    settings
        Overrides by name; those that are not springs are ignored.

    Returns
    -------
    HopperParams
        The changed copy.
    """
    return replace(params, **spring_settings(settings))


def patch_model(model: mujoco.MjModel, settings: Mapping[str, float]) -> mujoco.MjModel:
    """A copy of the compiled hopper with the spring settings patched in: ``jnt_stiffness``
    (k_B, k_C) and ``qpos_spring`` (alpha12, alpha23) of th12 / th23. MuJoCo's passive spring
    force and its energy (the stance law's E, eq. 15) both read these.

    Parameters
    ----------
    model
        The compiled hopper (left unchanged).
    settings
        Overrides by name; those that are not springs are ignored.

    Returns
    -------
    mujoco.MjModel
        The patched copy.
    """
    patched = copy.deepcopy(model)
    for name, value in spring_settings(settings).items():
        jid = _id(patched, mujoco.mjtObj.mjOBJ_JOINT, SPRING_JOINT[name])
        if name.startswith("k_"):
            patched.jnt_stiffness[jid] = value
        else:
            patched.qpos_spring[patched.jnt_qposadr[jid]] = value
    return patched


#: The MJCF attribute of each spring parameter on its joint (the compiler's angles are radians).
SPRING_ATTRIBUTE = {"k_B": "stiffness", "k_C": "stiffness", "alpha12": "springref",
                    "alpha23": "springref"}  # fmt: skip


def patch_mjcf(xml: MjcfSource, settings: Mapping[str, float], name: str = "hopper.xml") -> bytes:
    """The MJCF with the spring settings written into the ``<joint>`` elements of th12 / th23
    through an XML parser (never by text search: comments, quoting and encodings are the
    parser's business), its ``<include>`` files inlined (:func:`standalone_mjcf`), so that a
    run's log carries the model it ran; the result compiles to :func:`patch_model` of the
    original (``repr`` round-trips the doubles).

    Parameters
    ----------
    xml
        A file (None: the package's) or its bytes.
    settings
        Overrides by name; those that are not springs are ignored.
    name
        The name of MJCF bytes in errors.

    Returns
    -------
    bytes
        The patched, standalone MJCF (UTF-8).

    Raises
    ------
    ModelError
        If the MJCF cannot be read or parsed, an include fails, or it has not exactly one
        ``<joint>`` of the name a setting needs.
    """
    root = _mjcf_tree(xml, name)
    for setting, value in spring_settings(settings).items():
        joint_name = SPRING_JOINT[setting]
        joints = [el for el in root.iter("joint") if el.get("name") == joint_name]
        if len(joints) != 1:
            raise ModelError(
                f"MJCF {name} has {len(joints)} <joint name={joint_name!r}> elements to set "
                f"{setting} in; it needs exactly one"
            )
        joints[0].set(SPRING_ATTRIBUTE[setting], repr(float(value)))
    return _xml_bytes(root)


def has_includes(mjcf: bytes) -> bool:
    """Whether an MJCF text has an ``<include>`` element (parsed as XML; comments do not
    count). A text that is not XML has none (its compile reports it).

    Parameters
    ----------
    mjcf
        The MJCF text.

    Returns
    -------
    bool
        True if it has an ``<include>``.
    """
    try:
        root = ET.fromstring(mjcf)
    except ET.ParseError:
        return False
    return any(True for _ in root.iter("include"))


def standalone_mjcf(xml: MjcfSource, name: str = "hopper.xml") -> bytes:
    """The MJCF as one text: every ``<include file=...>`` (relative to the main file's folder,
    as MuJoCo resolves it) replaced by the children of the included file's ``<mujoco>``.

    Parameters
    ----------
    xml
        A file (None: the package's) or its bytes (includes then relative to the working
        directory).
    name
        The name of MJCF bytes in errors.

    Returns
    -------
    bytes
        The MJCF with its includes inlined (UTF-8).

    Raises
    ------
    ModelError
        One line, if a file cannot be read, is not XML, an ``<include>`` lacks ``file=`` or
        includes a file whose root is not ``<mujoco>``, or includes nest deeper than
        :data:`MAX_INCLUDE_DEPTH`.
    """
    return _xml_bytes(_mjcf_tree(xml, name))


#: The MJCF elements that can load a file of their own (an asset), by tag.
FILE_ASSET_TAGS = ("mesh", "texture", "hfield", "skin")


def file_assets(mjcf: bytes, name: str = "hopper.xml") -> list[tuple[str, str]]:
    """The files an MJCF text loads besides itself: the ``file=`` of its meshes, textures,
    height fields and skins (parsed as XML, as :func:`has_includes` does).

    Parameters
    ----------
    mjcf
        The MJCF text (its includes inlined, :func:`standalone_mjcf`).
    name
        Its name, in errors.

    Returns
    -------
    list of (str, str)
        ``(tag, file)`` for each such element, in document order.

    Raises
    ------
    ModelError
        One line, if the text is not XML.
    """
    root = _parse_xml(mjcf, name)
    return [(el.tag, el.get("file", "")) for el in root.iter() if el.tag in FILE_ASSET_TAGS
            and el.get("file")]  # fmt: skip


#: Nesting of <include> beyond this is an error (a file including itself).
MAX_INCLUDE_DEPTH = 16


def _mjcf_tree(xml: MjcfSource, name: str) -> ET.Element:
    """The MJCF's element tree, comments kept and includes inlined; every failure is one
    :class:`ModelError` line."""
    if isinstance(xml, bytes):
        return _inline(_parse_xml(xml, name), Path.cwd(), name, 0)
    path = Path(xml) if xml is not None else MODEL_XML
    return _inline(_parse_xml(_read_mjcf(path), str(path)), path.parent, str(path), 0)


def _read_mjcf(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ModelError(f"cannot read MJCF file {path}: {exc.strerror}") from None


def _parse_xml(data: bytes, name: str) -> ET.Element:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    try:
        return ET.fromstring(data, parser)
    except ET.ParseError as exc:
        try:
            data.decode("utf-8")
        except UnicodeDecodeError as bad:
            raise ModelError(
                f"MJCF {name} is not UTF-8 text (byte 0x{data[bad.start]:02x} at offset "
                f"{bad.start}) and declares no other encoding; save it as UTF-8"
            ) from None
        raise ModelError(f"malformed MJCF {name}: {exc}") from None


def _inline(root: ET.Element, base: Path, name: str, depth: int) -> ET.Element:
    if depth > MAX_INCLUDE_DEPTH:
        raise ModelError(f"MJCF {name}: <include> nested deeper than {MAX_INCLUDE_DEPTH}")
    for parent in list(root.iter()):
        if not any(child.tag == "include" for child in parent):
            continue
        children: list[ET.Element] = []
        for child in parent:
            if child.tag != "include":
                children.append(child)
                continue
            file = child.get("file")
            if not file:
                raise ModelError(f"MJCF {name}: an <include> without file=")
            path = base / file
            sub = _inline(_parse_xml(_read_mjcf(path), str(path)), base, str(path), depth + 1)
            if sub.tag != "mujoco":
                raise ModelError(f"MJCF {path}: an included file's root must be <mujoco>")
            children.extend(sub)
        parent[:] = children
    return root


def _xml_bytes(root: ET.Element) -> bytes:
    return ET.tostring(root, encoding="utf-8", xml_declaration=False) + b"\n"


# ------------------------------------------------------------------ the gains file
#: ``"kind"`` and ``"version"`` of a gains file (JSON, see :func:`load_gains`).
GAINS_KIND = "mjhop.gains"
GAINS_VERSION = 1
#: SI unit of each gain in a gains file (the :class:`Gains` docstring, eqs. 11-17 and 22).
GAIN_UNITS = {"D_B": "N m s/rad", "D_C": "N m s/rad", "P": "N m/m", "D": "N m s/m",
              "P_Pi": "m/(kg m^2/s)", "E0": "J", "P_E": "1/s", "P_r": "N m/rad",
              "D_r": "N m s/rad", "P_sigma": "1"}  # fmt: skip
#: The keys a gains file may have (``note`` optional).
GAINS_FILE_KEYS = ("kind", "version", "units", "gains", "note")


class GainsFileError(SettingError):
    """A gains file that cannot be read or is not a valid one (the message is one line)."""


T = TypeVar("T")


def load_gains(path: str | Path) -> Gains:
    """The gains of a gains file: a JSON object ``{"kind": "mjhop.gains", "version": 1,
    "units": {NAME: UNIT}, "gains": {NAME: VALUE}, "note": {...}}`` with every gain of
    :class:`Gains` exactly once, its unit as :data:`GAIN_UNITS` says, and a physical value
    (:func:`check_setting`); ``note`` is optional provenance.

    Parameters
    ----------
    path
        The gains file.

    Returns
    -------
    Gains
        The file's gains.

    Raises
    ------
    GainsFileError
        Naming the file and the bad key or value, for anything else.
    """
    return read_gains_file(path, _gains_from_doc)


#: A gains file is a few hundred bytes; a schedule a few hundred nodes.
MAX_GAINS_FILE = 10 << 20


def _bounded_int(text: str) -> int | float:
    """A JSON integer: as an int up to 18 digits (exact), else a float if finite (a gain is
    a double either way), else a ValueError."""
    if len(text.lstrip("-")) <= 18:
        return int(text)
    value = float(text) if len(text) < 400 else math.inf
    if not math.isfinite(value):
        raise ValueError(f"the integer {text[:20]}... ({len(text)} digits) is not a finite double")
    return value


def read_gains_file(path: str | Path, parse: Callable[[Any], T]) -> T:
    """``parse`` of the JSON document in ``path``.

    Parameters
    ----------
    path
        The file (at most :data:`MAX_GAINS_FILE` bytes).
    parse
        Turns the JSON document into the result; raises a SettingError for a bad one.

    Returns
    -------
    T
        What ``parse`` returns.

    Raises
    ------
    GainsFileError
        Naming the file, if it cannot be read, is too large, is not JSON (or holds an integer
        too long or is nested too deep) or ``parse`` raises a SettingError.
    """
    path = Path(path)
    try:
        if path.stat().st_size > MAX_GAINS_FILE:
            raise GainsFileError(f"gains file {path} is larger than {MAX_GAINS_FILE} bytes")
        doc = json.loads(path.read_text(), parse_int=_bounded_int)
    except (OSError, UnicodeDecodeError) as exc:
        raise GainsFileError(f"cannot read gains file {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise GainsFileError(f"gains file {path} is not JSON: {exc}") from None
    except (RecursionError, ValueError) as exc:  # nested too deep; an integer too long
        reason = "nested too deep" if isinstance(exc, RecursionError) else str(exc)
        raise GainsFileError(f"gains file {path} is not a gains file: {reason}") from None
    try:
        return parse(doc)
    except SettingError as exc:
        raise GainsFileError(f"gains file {path}: {exc}") from None


def _gains_from_doc(doc: Any) -> Gains:
    if not isinstance(doc, dict):
        raise SettingError("must be a JSON object")
    extra = sorted(set(doc) - set(GAINS_FILE_KEYS))
    if extra:
        raise SettingError(f"unknown key(s) {extra}; allowed: {list(GAINS_FILE_KEYS)}")
    version = doc.get("version")
    if doc.get("kind") != GAINS_KIND or isinstance(version, bool) or version != GAINS_VERSION:
        raise SettingError(f"kind/version {doc.get('kind')!r}/{doc.get('version')!r}: "
                           f"expected {GAINS_KIND!r}/{GAINS_VERSION}")  # fmt: skip
    units, values = doc.get("units"), doc.get("gains")
    for key, table in (("units", units), ("gains", values)):
        if not isinstance(table, dict):
            raise SettingError(f"{key!r} must be an object of every gain: {list(GAIN_NAMES)}")
        unknown = sorted(set(table) - set(GAIN_NAMES))
        missing = [n for n in GAIN_NAMES if n not in table]
        if unknown or missing:
            raise SettingError(f"{key!r}: unknown gain(s) {unknown}, missing gain(s) {missing}")
    assert isinstance(units, dict) and isinstance(values, dict)
    wrong = [f"{n} in {units[n]!r}" for n in GAIN_NAMES if units[n] != GAIN_UNITS[n]]
    if wrong:
        raise SettingError(f"wrong unit(s): {', '.join(wrong)}; expected {GAIN_UNITS}")
    for name in GAIN_NAMES:  # bool is an int to Python, not a gain
        if isinstance(values[name], bool):
            raise SettingError(f"nonphysical {name}={plain(values[name])}: must be a number")
    return Gains(**{n: check_setting(n, values[n]) for n in GAIN_NAMES})


def file_settings(
    gains: Gains | None, settings: Mapping[str, float], free: Container[str] = ()
) -> dict[str, float]:
    """The overrides of a run given ``--gains FILE`` and ``--set``: the file's gains that
    differ from the defaults, then every ``--set`` on top (``--set`` wins).

    Parameters
    ----------
    gains
        The gains file's gains (None: no file).
    settings
        The ``--set`` overrides by name.
    free
        Names not taken from the file (a continuation's or chart's own axes).

    Returns
    -------
    dict[str, float]
        The overrides by name.
    """
    base = {} if gains is None else gains.as_dict()
    default = Gains().as_dict()
    chosen = {k: v for k, v in base.items() if v != default[k] and k not in free}
    return {**chosen, **settings}
