"""Speed-step responses in MuJoCo: how many strides the speed loop (eqs. 18-22) needs to settle.

* From the gait: start on the MuJoCo gait at v_d = 0, step v_d to +0.5 m/s at a lift-off, hold
  :data:`HOLD` strides, step back to 0 and hold again.
* From the standing drop: :func:`mjhop.gait.begin_run` at +0.5 m/s (with the speed ramp from
  rest, as ``mjhop run``), :data:`DROP_STRIDES` strides.

A segment has settled at the first stride from which every stride's mean speed (x_G advance
over T) stays within 1 % of the step's size (:data:`SETTLE_TOL` x |0.5 m/s|) of the target,
to the end of the segment; ``None`` if it never does.

With ``feedforward`` each response is also run with the K_v feed-forward
(:attr:`mjhop.sim.Simulator.K_v_feedforward`): at every change of v_d (the step, each stride of
the ramp) K_v moves by K_v*(new v_d) - K_v*(old v_d), the orbits' K_v from :func:`orbit_table`.

What bounds the settling (:func:`linear_step`): on the reference model's stride map linearised at
the orbit x*(v_to) (A = DP by saltation, eqs. 26-27; c = d speed / dx,
:func:`mjhop.analysis.robustness.gsn.linear_stride_map`), a step starts from e_0 = x*(v_from) -
x*(v_to) (its
K_v part 0 with the feed-forward) and the speed error is c A^k e_0. Split by the eigenvalues
mu_i of A (:func:`modal_speeds`), mode i contributes m_i |mu_i|^k at most, and keeps the speed
outside the 1 % band until n_i = ln(band / m_i) / ln |mu_i| strides: the mode with the largest
n_i sets the floor. (The modes need not be orthogonal, so the m_i can exceed the error itself.)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from mjhop.analysis.floquet.gait_table import STEP, gait_table
from mjhop.analysis.floquet.monodromy import monodromy
from mjhop.analysis.floquet.multipliers import Multiplier, analyse
from mjhop.analysis.floquet.orbit import Orbit, periodic_orbit
from mjhop.analysis.maps.poincare import K_V
from mjhop.analysis.maps.reference.model import ReferenceMap
from mjhop.analysis.robustness.disturbances import mujoco_gait
from mjhop.analysis.robustness.gsn import INDICATORS, REDUCED, linear_stride_map
from mjhop.control import Phase
from mjhop.feedback import StrideFeedback
from mjhop.gait import GaitTable, begin_run, load_gait
from mjhop.params import Gains, SettingError, standing_drop
from mjhop.sim import LIFTOFF_GUARD, RAMP_RATE, Event, Simulator
from mjhop.transition import DROP

#: The step and its return: v_d from V_FROM to V_TO and back (m/s).
V_FROM, V_TO = 0.0, 0.5
#: Strides per segment of the step from the gait, and of the run from the drop.
HOLD, DROP_STRIDES = 60, 100
SETTLE_TOL = 0.01


def settling_stride(speeds: list[float], target: float, size: float) -> int | None:
    """The first stride (0-based) from which every speed is within SETTLE_TOL x |size| of
    target; None if the last one is not.

    Parameters
    ----------
    speeds
        The strides' mean speeds (m/s).
    target
        The target speed (m/s).
    size
        The step's size (m/s).

    Returns
    -------
    int or None
        The settling stride.
    """
    off = np.abs(np.asarray(speeds) - target) > SETTLE_TOL * abs(size)
    if off.size == 0 or off[-1]:
        return None
    outside = np.flatnonzero(off)
    return int(outside[-1]) + 1 if outside.size else 0


def orbit_table(gains: Gains) -> tuple[GaitTable, str]:
    """The orbits whose K_v*(v_d) the feed-forward uses, and where they come from:
    ``assets/orbits.json`` when it fits the gains (P_sigma exempt), else the MuJoCo orbits
    (:func:`mjhop.analysis.floquet.gait_table.gait_table`) from V_FROM to V_TO every STEP m/s. K_v*
    is linear
    between the table's speeds (:meth:`mjhop.gait.GaitTable.K_v`).

    Parameters
    ----------
    gains
        The controller gains.

    Returns
    -------
    tuple[GaitTable, str]
        The table and where it comes from.
    """
    table = load_gait(gains)
    if table is not None:
        return table, "assets/orbits.json"
    n = int(round(abs(V_TO - V_FROM) / STEP)) + 1
    speeds = np.linspace(min(V_FROM, V_TO), max(V_FROM, V_TO), n)
    return gait_table(speeds, gains), f"MuJoCo orbits at {n} speeds, {STEP:g} m/s apart"


def _simulator(gains: Gains, v_d: float, table: GaitTable | None) -> Simulator:
    sim = Simulator(gains, v_d)
    if table is not None:
        sim.K_v_feedforward = table.K_v
    return sim


def _speeds(sim: Simulator, strides: int) -> list[float]:
    result = sim.run(strides)
    if result.fall is not None:
        raise RuntimeError(f"the step response fell: {result.fall.kind} ({result.fall.reason})")
    return [r.speed for r in result.strides]


def from_gait(gains: Gains, table: GaitTable | None = None) -> dict[str, Any]:
    """The step V_FROM -> V_TO and back, from the gait at V_FROM (with the K_v feed-forward
    of ``table``'s orbits if given).

    Parameters
    ----------
    gains
        The controller gains.
    table
        The orbits of the K_v feed-forward (None: without it).

    Returns
    -------
    dict[str, Any]
        ``segments``: per step, ``v_from``, ``v_to`` (m/s), ``speeds`` (m/s, per stride) and
        ``settling_strides``.

    Raises
    ------
    RuntimeError
        If the hopper falls.
    """
    sim = _simulator(gains, V_FROM, table)
    sim.reset(mujoco_gait(gains, V_FROM).x_hat)
    segments = []
    for v_from, v_to in ((V_FROM, V_TO), (V_TO, V_FROM)):
        sim.v_d = v_to
        speeds = _speeds(sim, HOLD)
        step = v_to - v_from
        segments.append(
            {
                "v_from": v_from,
                "v_to": v_to,
                "speeds": speeds,
                "settling_strides": settling_stride(speeds, v_to, step),
            }  # fmt: skip
        )
    return {"segments": segments}


def from_drop(gains: Gains, table: GaitTable | None = None) -> dict[str, Any]:
    """The run from the standing drop to V_TO (with the ramp of ``mjhop run``; with the K_v
    feed-forward of ``table``'s orbits at each of the ramp's strides if given).

    Parameters
    ----------
    gains
        The controller gains.
    table
        The orbits of the K_v feed-forward (None: without it).

    Returns
    -------
    dict[str, Any]
        ``v_to`` (m/s), ``speeds`` (m/s, per stride) and ``settling_strides``.

    Raises
    ------
    RuntimeError
        If the hopper falls.
    """
    sim = _simulator(gains, V_TO, table)
    begin_run(sim, "drop", V_TO)
    speeds = _speeds(sim, DROP_STRIDES)
    return {"v_to": V_TO, "speeds": speeds,
            "settling_strides": settling_stride(speeds, V_TO, V_TO - V_FROM)}  # fmt: skip


def modal_speeds(A: np.ndarray, c: np.ndarray, e0: np.ndarray, band: float) -> list[dict[str, Any]]:
    """The speed error c A^k e_0 by the eigenvalues of A (a conjugate pair once, Im mu >= 0):
    mu, |mu|, the amplitude m of its term (|c v_i a_i| with e_0 = V a; twice that for a pair)
    and n = ln(band / m) / ln |mu| (0 where m <= band), largest n first.

    Parameters
    ----------
    A
        The linearised stride map, shape (9, 9).
    c
        d speed / dx, shape (9,).
    e0
        The initial error, shape (9,).
    band
        The settling band (m/s).

    Returns
    -------
    list[dict[str, Any]]
        Per mode ``re``, ``im``, ``abs``, ``amplitude`` (m/s) and ``floor_strides``.
    """
    mu, V = np.linalg.eig(A)
    amp = np.abs((c @ V) * np.linalg.solve(V, e0))
    modes = []
    for i in np.flatnonzero(mu.imag >= 0):
        m = float(amp[i] * (2.0 if mu[i].imag > 0 else 1.0))
        n = float(np.log(band / m) / np.log(abs(mu[i]))) if m > band and mu[i] != 0 else 0.0
        modes.append({"re": float(mu[i].real), "im": float(mu[i].imag),
                      "abs": float(abs(mu[i])), "amplitude": m, "floor_strides": n})  # fmt: skip
    return sorted(modes, key=lambda mode: -mode["floor_strides"])


def _label(mode: dict[str, Any], multipliers: Sequence[Multiplier]) -> str:
    """The Floquet label (controlled, internal, structural) of the multiplier nearest the
    mode's."""
    mu = complex(mode["re"], abs(mode["im"]))
    return min(multipliers, key=lambda m: abs(complex(m.mu.real, abs(m.mu.imag)) - mu)).label


def linear_step(
    models: dict[float, ReferenceMap], orbits: dict[float, Orbit], v_from: float, v_to: float
) -> dict[str, Any]:
    """The step v_from -> v_to on the reference model's linearised map (module docstring),
    plain and with the feed-forward: the predicted speeds for HOLD strides, their settling
    stride, and the modes by their floor (the first labelled).

    Parameters
    ----------
    models
        The reference model at each of the two speeds (v_d -> map).
    orbits
        Its orbit at each of the two speeds (v_d -> orbit).
    v_from
        The speed before the step (m/s).
    v_to
        The speed after it (m/s).

    Returns
    -------
    dict[str, Any]
        ``v_from``, ``v_to`` and, under ``plain`` and ``feedforward``, the ``speeds``, the
        ``modes`` (:func:`modal_speeds`) and ``settling_strides``.
    """
    model, orbit = models[v_to], orbits[v_to]
    lin = linear_stride_map(model, orbit)
    multipliers = analyse(monodromy(model, orbit, method="saltation")).multipliers
    c = lin.C[INDICATORS.index("speed")]
    band = SETTLE_TOL * abs(v_to - v_from)
    idx = list(REDUCED)
    doc: dict[str, Any] = {"v_from": v_from, "v_to": v_to}
    for name in ("plain", "feedforward"):
        e = (orbits[v_from].x_hat - orbit.x_hat)[idx]
        if name == "feedforward":
            e[idx.index(K_V)] = 0.0
        speeds = [v_to + float(c @ np.linalg.matrix_power(lin.A, k) @ e) for k in range(HOLD)]
        modes = modal_speeds(lin.A, c, e, band)
        modes[0]["label"] = _label(modes[0], multipliers)
        doc[name] = {"speeds": speeds, "modes": modes,
                     "settling_strides": settling_stride(speeds, v_to, v_to - v_from)}  # fmt: skip
    return doc


def step_responses(gains: Gains, feedforward: bool = False) -> dict[str, Any]:
    """Both responses for one gain set, with the gains; with ``feedforward`` also both with the
    K_v feed-forward (under ``"feedforward"``, with its table's K_v* at V_FROM and V_TO), and
    the step and its return on the linearised map, plain and with it (``"linear"``).

    Parameters
    ----------
    gains
        The controller gains.
    feedforward
        Also run with the K_v feed-forward, and on the linearised map.

    Returns
    -------
    dict[str, Any]
        ``gains``, ``gait`` (:func:`from_gait`), ``drop`` (:func:`from_drop`) and, with
        ``feedforward``, ``feedforward`` and ``linear`` (:func:`linear_step`).

    Raises
    ------
    RuntimeError
        If a response falls.
    """
    doc: dict[str, Any] = {"gains": gains.as_dict(), "gait": from_gait(gains),
                           "drop": from_drop(gains)}  # fmt: skip
    if feedforward:
        table, source = orbit_table(gains)
        doc["feedforward"] = {
            "table": source,
            "K_v_star": {f"{v:g}": table.K_v(v) for v in (V_FROM, V_TO)},
            "gait": from_gait(gains, table),
            "drop": from_drop(gains, table),
        }
        models = {v: ReferenceMap.load(v, gains) for v in (V_FROM, V_TO)}
        orbits = {v: periodic_orbit(model) for v, model in models.items()}
        steps = ((V_FROM, V_TO), (V_TO, V_FROM))
        doc["linear"] = [linear_step(models, orbits, a, b) for a, b in steps]
    return doc


def with_compared(sets: dict[str, Gains], compared: list[tuple[str, Gains]]) -> dict[str, Gains]:
    """``sets`` and the ``--compare`` sets after them; a label given twice is an error.

    Parameters
    ----------
    sets
        Label -> gains.
    compared
        The ``--compare`` sets, (label, gains).

    Returns
    -------
    dict[str, Gains]
        All the sets, in order.

    Raises
    ------
    SettingError
        If a compared label is already taken.
    """
    out = dict(sets)
    for label, gains in compared:
        if label in out:
            raise SettingError(f"--compare {label}=...: the label {label!r} is already taken "
                               f"(taken: {', '.join(out)})")  # fmt: skip
        out[label] = gains
    return out


def step_table(docs: dict[str, dict[str, Any]]) -> str:
    """One line per gain set (and per set with the feed-forward): the strides to settle.

    Parameters
    ----------
    docs
        Label -> :func:`step_responses`'s result.

    Returns
    -------
    str
        The lines, with the linearised predictions where present.
    """
    lines = []
    for label, doc in docs.items():
        runs = [(label, doc)]
        if "feedforward" in doc:
            runs.append((f"{label} + K_v feed-forward", doc["feedforward"]))
        for name, run in runs:
            settle = [seg["settling_strides"] for seg in run["gait"]["segments"]]
            lines.append(f"{name}: v_d step 0 -> +0.5 -> 0 settles in {settle} strides; from "
                         f"the drop in {run['drop']['settling_strides']}")  # fmt: skip
        for seg in doc.get("linear", []):
            for kind in ("plain", "feedforward"):
                pred, slow = seg[kind], seg[kind]["modes"][0]
                lines.append(f"  linearised, {seg['v_from']:g} -> {seg['v_to']:g}, {kind}: "
                             f"{pred['settling_strides']} strides; floor "
                             f"{slow['floor_strides']:.1f} from the {slow['label']} |mu| = "
                             f"{slow['abs']:.3f} (amplitude "
                             f"{slow['amplitude']:.3f} m/s)")  # fmt: skip
    return "\n".join(lines)


def measured_segment(
    sim: Simulator, v_to: float, strides: int, rate: float | None, v_from: float | None = None
) -> dict[str, Any]:
    """From the simulator's state at a lift-off, v_d to ``v_to`` (a step, or a ramp of
    ``rate`` m/s per stride: then a stride feedback's x_hat*(v_d) is rate-limited with it),
    stepped one step at a time for ``strides`` strides, measuring per stride the mean speed,
    the motors' saturation (steps where a commanded torque exceeds its ctrlrange) and the
    friction the contact uses, max |f_t| / f_n over the loaded stance (f_n above
    LOADED_FORCE, from LIFTOFF_GUARD after touchdown on: the impact's first steps sit on the
    friction cone of any gains) and, apart, over the whole stance.

    Parameters
    ----------
    sim
        A simulator at a lift-off.
    v_to
        The target speed (m/s).
    strides
        How many strides to run.
    rate
        None for a step of v_d, else the ramp's rate (m/s per stride).
    v_from
        Where the step starts (m/s), for its size; default the simulator's v_d (a run from
        the drop with v_d already at v_to starts from rest: 0).

    Returns
    -------
    dict
        speeds, fell (None or the fall's kind), saturated_steps, max_friction_ratio,
        saturated_feedback_strides.
    """
    v_from = sim.v_d if v_from is None else v_from
    if rate is None:
        sim.v_d = v_to
    else:
        sim.ramp(v_to, rate)
    m, d = sim.model, sim.data
    limits = np.array(sim.torque_limits)
    force = np.zeros(6)
    speeds: list[float] = []
    saturated = 0
    friction = friction_all = 0.0
    n_sat0 = sim.run_state.n_saturated
    fell = None
    while len(speeds) < strides:
        event = sim.step()
        if np.any(np.abs(d.ctrl) > limits):
            saturated += 1
        if sim.phase is Phase.STANCE and d.ncon > 0:
            mujoco.mj_contactForce(m, d, 0, force)
            if force[0] > LOADED_FORCE:
                ratio = float(np.hypot(force[1], force[2]) / force[0])
                friction_all = max(friction_all, ratio)
                if sim.time - sim.ev.t_touchdown >= LIFTOFF_GUARD:
                    friction = max(friction, ratio)
        if event is Event.LIFTOFF:
            assert sim.last_stride is not None
            speeds.append(sim.last_stride.speed)
        elif event is Event.FALL:
            fell = sim.fall.kind if sim.fall is not None else "fall"
            break
    return {
        "v_from": v_from,
        "v_to": v_to,
        "rate": rate,
        "speeds": speeds,
        "settling_strides": None if fell else settling_stride(speeds, v_to, v_to - v_from),
        "fell": fell,
        "saturated_steps": saturated,
        "saturated_feedback_strides": sim.run_state.n_saturated - n_sat0,
        "max_friction_ratio": friction,
        "max_friction_ratio_with_impact": friction_all,
    }


#: The normal force (N) above which a stance counts as loaded for the friction ratio.
LOADED_FORCE = 50.0
#: The wheel's rate th_r dot in qvel (the coordinate a step's kick disturbs).
WHEEL_RATE = 5
#: The speed steps of the stride feedback's measurement: from the gait at 0, and back.
FEEDBACK_STEPS = ((0.0, 0.5), (0.5, 0.0), (0.0, -0.5))


def feedback_steps(
    gains: Gains,
    feedback: StrideFeedback | None,
    rate: float | None = None,
    hold: int = 30,
    kick: float = 0.0,
) -> dict[str, Any]:
    """The speed steps of :data:`FEEDBACK_STEPS` (each from the gait at its v_from, corrected at
    once; the gait table's state, or MuJoCo's orbit for gains the table does not fit) and the
    standing drop to V_TO, in MuJoCo with the stride ``feedback`` (None: the paper's
    controller), measured by :func:`measured_segment`. A feedback's planned transitions
    (:mod:`mjhop.transition`) run where they cover a step; from the drop, one to V_TO
    replaces the ramp.

    Parameters
    ----------
    gains
        The gains (u_paper).
    feedback
        The stride feedback or None.
    rate
        None: steps of v_d (and the drop with the paper's ramp); else the ramp's rate for
        every segment and the drop.
    hold
        Strides per segment.
    kick
        A disturbance at each step from the gait: the wheel's rate (rad/s) added at the
        lift-off of the step, before its correction (0: none; a planned transition then starts
        off its plan).

    Returns
    -------
    dict
        ``segments`` (as :func:`measured_segment`) and ``drop``.
    """
    segments = []
    for v_from, v_to in FEEDBACK_STEPS:
        sim = Simulator(gains, v_from)
        sim.feedback = feedback
        if load_gait(gains) is not None:
            begin_run(sim, "gait", v_from)
        else:  # gains the gait table was not computed for (a designed set): MuJoCo's orbit
            sim.reset(mujoco_gait(gains, v_from).x_hat)
            if feedback is not None:
                sim.apply_feedback()
        if kick:
            sim.data.qvel[WHEEL_RATE] += kick
            sim.apply_feedback()
        segments.append(measured_segment(sim, v_to, hold, rate))
    sim = Simulator(gains, 0.0)
    sim.feedback = feedback
    if rate is None and feedback is not None and feedback.transition(DROP, V_TO) is not None:
        begin_run(sim, "drop", V_TO)  # v_d = V_TO at once: the planned transition, no ramp
        drop = measured_segment(sim, V_TO, 3 * hold, None, v_from=V_FROM)
    else:
        sim.reset(standing_drop(sim.params))
        drop = measured_segment(sim, V_TO, 3 * hold, rate if rate is not None else RAMP_RATE)
    return {"gains": gains.as_dict(), "gait": {"segments": segments}, "drop": drop}
