"""Robustness of the gait in MuJoCo: survivable ground steps and pushes, a basin estimate, and
the gait sensitivity norm (:mod:`mjhop.analysis.robustness.gsn`) checked against simulated
disturbances.

Every trial starts on the MuJoCo gait's lift-off state x* at v_d and disturbs stride 0 at its
CoM apex (zdot_G = 0 in flight), where the tiptoe is highest:

* a ground step h: :attr:`mjhop.sim.Simulator.ground_height` := h for good (touchdown located
  at z_A = h). A step up to or above the tiptoe there trips the leg (a failure);
* a push p: :meth:`mjhop.sim.Simulator.apply_impulse`, a horizontal impulse on the upper body;
* a basin sample: no disturbance, a perturbed lift-off start (:func:`basin_starts`): the four
  angles and K_v by s x their envelope x xi (xi ~ N(0, I), from
  ``numpy.random.default_rng(seed)``), the four joint rates mass-weighted so that the
  perturbation's kinetic energy averages s^2 x the kinetic energy's range along the stride.
  The envelope of a coordinate is its range along the orbit's stride; for K_v, which is
  constant along a stride, the range of x_A - x_G it shifts (eq. 14).

**Returned within 1 % in 60 strides** (:func:`returned`): no fall, and each of the strides
:data:`RETURN_STRIDE` to :data:`RETURN_STRIDE` + :data:`CHECK_STRIDES` - 1 after the
disturbance has its mean speed within 1 % of :data:`SPEED_SCALE` of v_d and its period within
1 % of the reference period: the gait's T* after a push or in the basin; after a step, whose
gait is another orbit (E keeps its zero at z = 0, see :mod:`mjhop.analysis.robustness.gsn`), the
mean period of
those strides (the new gait has settled).

The largest step down, step up and push (each sign) are found by bisection, assuming one
interval of success from 0; the bracket's upper end is reported when it still returns.

With a stride feedback (:mod:`mjhop.feedback`, :attr:`Gait.feedback`) every trial runs the
closed loop: the simulator corrects each lift-off, the start included, and x* is the closed
loop's orbit.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from mjhop.analysis.floquet.orbit import periodic_orbit
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.analysis.maps.reference import dynamics as dy
from mjhop.analysis.maps.reference.model import ReferenceMap
from mjhop.analysis.robustness import gsn
from mjhop.feedback import StrideFeedback
from mjhop.gait import load_gait
from mjhop.params import SUPPORTED_SPEEDS, Gains
from mjhop.pool import Workers, map_ordered
from mjhop.sim import Event, Simulator, StrideRecord

#: The stride (counted from the disturbed one, 0) from which the gait must be back, and how
#: many strides from there are checked.
RETURN_STRIDE = 60
CHECK_STRIDES = 5
#: "Within 1 %": of this speed (m/s, the supported range's half-width) for the mean speed.
SPEED_SCALE = SUPPORTED_SPEEDS[1]
RETURN_TOL = 0.01
#: Bisection brackets (upper ends) and resolutions: steps in m, pushes in N s.
STEP_BRACKET, STEP_RESOLUTION = 0.2, 5e-4
PUSH_BRACKET, PUSH_RESOLUTION = 120.0, 0.05
#: Basin: the default number of samples and their scale s (in envelopes).
BASIN_SAMPLES, BASIN_SCALE = 100, 0.4
#: The MuJoCo GSN check: disturbance sizes (m, N s), strides compared, strides run (the steady
#: indicators after the step: the mean of the last 10).
CHECK_SIZES = {"step": 5e-4, "push": 0.5}
CHECK_COMPARED, CHECK_RUN = 40, 100


@dataclass(frozen=True)
class Gait:
    """The MuJoCo gait at v_d: its lift-off state x* and its stride's period T*.

    Attributes
    ----------
    gains
        The controller gains.
    v_d
        Target speed (m/s).
    x_hat
        The lift-off state x*, shape (13,): [q, qdot, K_v].
    period
        The stride's period T* (s).
    feedback
        The stride feedback of the closed loop (None: the paper's controller).
    """

    gains: Gains
    v_d: float
    x_hat: np.ndarray
    period: float
    feedback: StrideFeedback | None = None

    def simulator(self, start: np.ndarray | None = None) -> Simulator:
        """A simulator of this gait's controller at the lift-off state ``start`` (None: x*);
        with a feedback, the start is a lift-off the feedback corrects at once.

        Parameters
        ----------
        start
            The lift-off state, shape (13,) (None: x*).

        Returns
        -------
        Simulator
            The simulator, reset there.
        """
        sim = Simulator(self.gains, self.v_d)
        sim.reset(self.x_hat if start is None else start)
        if self.feedback is not None:
            sim.feedback = self.feedback
            sim.apply_feedback()
        return sim


def mujoco_gait(
    gains: Gains, v_d: float, feedback: StrideFeedback | None = None, workers: Workers = None
) -> Gait:
    """x* from ``assets/orbits.json`` when it fits the gains, else by Newton on the MuJoCo map
    from the reference model's orbit; T* from one stride of it. With a stride ``feedback``,
    the closed loop's orbit, by Newton from the feedback's x_hat*(v_d).

    Parameters
    ----------
    gains
        The controller gains.
    v_d
        Target speed (m/s).
    feedback
        The stride feedback (None: the paper's controller).
    workers
        Where Newton's finite differences run (:data:`mjhop.pool.Workers`).

    Returns
    -------
    Gait
        x* and T*.

    Raises
    ------
    NoOrbitError
        If Newton finds no orbit (:func:`mjhop.analysis.floquet.orbit.periodic_orbit`).
    FeedbackError
        v_d lies outside the feedback's nodes.
    """
    table = load_gait(gains)
    lo, hi = SUPPORTED_SPEEDS
    if feedback is not None:
        x0 = feedback.at(v_d)[1]
        closed = MuJoCoMap(gains, v_d, feedback=feedback)
        x = periodic_orbit(closed, x0, retry=True, workers=workers).x_hat
    elif table is not None and lo <= v_d <= hi:
        x = table.state(v_d)
    else:
        x0 = periodic_orbit(ReferenceMap.load(v_d, gains)).x_hat
        x = periodic_orbit(MuJoCoMap(gains, v_d), x0, retry=True).x_hat
    sim = Simulator(gains, v_d)
    if feedback is not None:
        sim.feedback = feedback
    _, record = sim.stride_map(x)
    return Gait(gains, v_d, x, record.period, feedback)


@dataclass(frozen=True)
class Trial:
    """One disturbed run: its strides (stride 0 disturbed) and whether and why it fell.

    Attributes
    ----------
    strides
        The strides' records, stride 0 disturbed.
    fall
        Why it fell (None: it did not).
    ground
        The ground height the run ended on (m).
    saturated
        The lift-offs at which the stride feedback's box clipped the correction (0 without
        one).
    """

    strides: list[StrideRecord]
    fall: str | None
    ground: float
    saturated: int = 0


def zdot_G(sim: Simulator, rc: dy.RodChain) -> float:
    """The CoM's vertical velocity at the simulator's state (zero at the apex).

    Parameters
    ----------
    sim
        The simulator.
    rc
        Its rod chain (:meth:`~mjhop.analysis.maps.reference.dynamics.RodChain.from_params`).

    Returns
    -------
    float
        zdot_G (m/s).
    """
    q, qdot = sim.data.qpos.tolist(), sim.data.qvel.tolist()
    return float(dy.com(rc, dy.pose(rc, q), q, qdot)[3])


class Tripped(RuntimeError):
    """The disturbance could not be applied at the apex (the message says why)."""


def to_apex(sim: Simulator, rc: dy.RodChain) -> Event | None:
    """Step to the flight's CoM apex (zdot_G <= 0); the event if one comes first.

    Parameters
    ----------
    sim
        The simulator, in flight.
    rc
        Its rod chain.

    Returns
    -------
    Event or None
        The event that came first, or None at the apex.
    """
    while zdot_G(sim, rc) > 0.0:
        event = sim.step()
        if event is not None:
            return event
    return None


def move_ground(sim: Simulator, h: float) -> None:
    """The ground to height h (m) under a hopper in flight: Tripped if h is at or above the
    tiptoe.

    Parameters
    ----------
    sim
        The simulator, in flight.
    h
        The new ground height (m).

    Raises
    ------
    Tripped
        If h is at or above the tiptoe.
    """
    if h >= sim.data.qpos[1]:
        raise Tripped(f"tripped: the step {h:.4g} m is above the tiptoe")
    sim.ground_height = h


def disturbed(
    gait: Gait, *, step: float = 0.0, push: float = 0.0, start: np.ndarray | None = None
) -> Simulator:
    """A simulator at x* (or ``start``), disturbed at stride 0's CoM apex if step or push.

    Parameters
    ----------
    gait
        The MuJoCo gait.
    step
        The ground step (m).
    push
        The horizontal impulse on the upper body (N s).
    start
        The lift-off state to start from, shape (13,) (None: x*).

    Returns
    -------
    Simulator
        The simulator at the apex after the disturbance (at the start without one).

    Raises
    ------
    Tripped
        If an event comes before the CoM apex, or the step is at or above the tiptoe.
    """
    sim = gait.simulator(start)
    if step or push:
        if to_apex(sim, dy.RodChain.from_params(sim.params)) is not None:
            raise Tripped("an event before the CoM apex")
        move_ground(sim, step)
        if push:
            sim.apply_impulse(push)
    return sim


def run_trial(
    gait: Gait,
    *,
    step: float = 0.0,
    push: float = 0.0,
    start: np.ndarray | None = None,
    strides: int = RETURN_STRIDE + CHECK_STRIDES,
) -> Trial:
    """``strides`` strides from x* (or ``start``), stride 0 disturbed at its CoM apex.

    Parameters
    ----------
    gait
        The MuJoCo gait.
    step
        The ground step (m).
    push
        The horizontal impulse on the upper body (N s).
    start
        The lift-off state to start from, shape (13,) (None: x*).
    strides
        The number of strides run.

    Returns
    -------
    Trial
        The run (no strides and a ``fall`` if the disturbance could not be applied).
    """
    try:
        sim = disturbed(gait, step=step, push=push, start=start)
    except Tripped as exc:
        return Trial([], str(exc), step)
    result = sim.run(strides)
    fall = None if result.fall is None else f"{result.fall.kind}: {result.fall.reason}"
    return Trial(result.strides, fall, sim.ground_height, sim.run_state.n_saturated)


def failure(trial: Trial, gait: Gait, settled_period: bool = False) -> str | None:
    """None if the trial is back within 1 % by stride RETURN_STRIDE (module docstring), else
    why not.

    Parameters
    ----------
    trial
        The run.
    gait
        The gait it was disturbed from.
    settled_period
        The reference period is the checked strides' mean (after a step) instead of T*.

    Returns
    -------
    str or None
        None if back, else why not (the fall, too few strides, or the period or speed off).
    """
    rows = trial.strides[RETURN_STRIDE : RETURN_STRIDE + CHECK_STRIDES]
    if trial.fall is not None:
        return trial.fall
    if len(rows) < CHECK_STRIDES:
        return f"only {len(trial.strides)} strides"
    T = np.array([r.period for r in rows])
    v = np.array([r.speed for r in rows])
    T_ref = float(T.mean()) if settled_period else gait.period
    if np.any(np.abs(T - T_ref) > RETURN_TOL * T_ref):
        return f"period not within {RETURN_TOL:.0%} of {T_ref:.5f} s by stride {RETURN_STRIDE}"
    if np.any(np.abs(v - gait.v_d) > RETURN_TOL * SPEED_SCALE):
        return f"speed not within {RETURN_TOL * SPEED_SCALE:.4g} m/s by stride {RETURN_STRIDE}"
    return None


def returned(trial: Trial, gait: Gait, settled_period: bool = False) -> bool:
    """Back within 1 % by stride RETURN_STRIDE (:func:`failure` is None).

    Parameters
    ----------
    trial
        The run.
    gait
        The gait it was disturbed from.
    settled_period
        The reference period is the checked strides' mean (after a step) instead of T*.

    Returns
    -------
    bool
        Whether the trial returned.
    """
    return failure(trial, gait, settled_period) is None


def step_failure(gait: Gait, h: float) -> str | None:
    """Why a ground step h does not return (:func:`failure` after a step).

    Parameters
    ----------
    gait
        The MuJoCo gait.
    h
        The ground step (m).

    Returns
    -------
    str or None
        None if it returns, else why not.
    """
    return failure(run_trial(gait, step=h), gait, settled_period=True)


def push_failure(gait: Gait, p: float) -> str | None:
    """Why a push p does not return (:func:`failure`).

    Parameters
    ----------
    gait
        The MuJoCo gait.
    p
        The horizontal impulse (N s).

    Returns
    -------
    str or None
        None if it returns, else why not.
    """
    return failure(run_trial(gait, push=p), gait)


def largest(
    fails: Callable[[float], str | None], bracket: float, resolution: float
) -> dict[str, Any]:
    """The largest w in (0, bracket] where fails(w) is None (w = 0 assumed to return), by
    bisection.

    Parameters
    ----------
    fails
        w -> why it fails (None: it returns).
    bracket
        The upper end of the bracket.
    resolution
        The bracket width at which the bisection stops.

    Returns
    -------
    dict[str, Any]
        ``value`` (the last success), ``first_failure`` and its ``failure`` (None if the
        bracket's end returns), ``trials``.
    """
    why = fails(bracket)
    if why is None:
        return {"value": bracket, "first_failure": None, "failure": None, "trials": 1}
    lo, hi, n = 0.0, bracket, 1
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        reason = fails(mid)
        n += 1
        if reason is None:
            lo = mid
        else:
            hi, why = mid, reason
    return {"value": lo, "first_failure": hi, "failure": why, "trials": n}


def survivable_disturbances(gait: Gait) -> dict[str, dict[str, Any]]:
    """The largest step down and up (m) and push forwards and backwards (N s) it returns from.

    Parameters
    ----------
    gait
        The MuJoCo gait.

    Returns
    -------
    dict[str, dict[str, Any]]
        ``step_down``, ``step_up``, ``push_forward``, ``push_backward``: each :func:`largest`'s.
    """
    return {
        "step_down": largest(lambda h: step_failure(gait, -h), STEP_BRACKET, STEP_RESOLUTION),
        "step_up": largest(lambda h: step_failure(gait, h), STEP_BRACKET, STEP_RESOLUTION),
        "push_forward": largest(lambda p: push_failure(gait, p), PUSH_BRACKET, PUSH_RESOLUTION),
        "push_backward": largest(lambda p: push_failure(gait, -p), PUSH_BRACKET, PUSH_RESOLUTION),
    }


#: The perturbed coordinates of a basin sample: the four angles with K_v, and the four rates.
ANGLES_KV = (2, 3, 4, 5, 12)
RATES = (8, 9, 10, 11)


def envelope(gait: Gait) -> tuple[np.ndarray, float]:
    """Per coordinate of x_hat, its range along the orbit's stride (K_v: that of x_A - x_G),
    and the range of the kinetic energy (J) along it.

    Parameters
    ----------
    gait
        The MuJoCo gait.

    Returns
    -------
    tuple[numpy.ndarray, float]
        The ranges, shape (13,), and the kinetic energy's range (J).
    """
    sim = gait.simulator()
    rc = dy.RodChain.from_params(sim.params)
    rows, offsets, kinetic = [], [], []
    while True:
        q, qdot = sim.data.qpos.copy(), sim.data.qvel.copy()
        rows.append(np.concatenate([q, qdot]))
        offsets.append(q[0] - float(dy.com(rc, dy.pose(rc, list(q)), q, qdot)[0]))
        kinetic.append(0.5 * qdot @ dy.mass_matrix(rc, q) @ qdot)
        if sim.step() is Event.LIFTOFF:
            break
    span = np.append(np.ptp(np.array(rows), axis=0), np.ptp(offsets))
    return span, float(np.ptp(kinetic))


def basin_starts(gait: Gait, samples: int, scale: float, seed: int) -> np.ndarray:
    """Perturbed lift-off starts, xi ~ N(0, I) from ``default_rng(seed)``: each angle and K_v
    by scale x its envelope x xi; the four joint rates (the tiptoe's velocity kept) by
    c R^-1 xi with H_rates = R^T R (the mass matrix's block at x*) and c^2 = scale^2 dK / 2, so
    that the perturbation's kinetic energy 1/2 dqdot^T H dqdot averages scale^2 dK (dK: the
    range of the kinetic energy along the stride). Relative joint rates scaled one by one would
    swing the whole chain about the tiptoe (a rate of the foot, 1 kg, moves the 59 kg body).

    Parameters
    ----------
    gait
        The MuJoCo gait.
    samples
        The number of starts.
    scale
        Their scale s (in envelopes).
    seed
        The seed of ``default_rng``.

    Returns
    -------
    numpy.ndarray
        The starts, shape (samples, 13).

    Raises
    ------
    ValueError
        If ``samples`` < 1 or ``scale`` is not positive.
    """
    if samples < 1 or not scale > 0:
        raise ValueError(f"samples={samples}, scale={scale}: need samples >= 1 and scale > 0")
    rng = np.random.default_rng(seed)
    xi = rng.standard_normal((samples, len(ANGLES_KV) + len(RATES)))
    span, dK = envelope(gait)
    rc = dy.RodChain.from_params(Simulator(gait.gains, gait.v_d).params)
    H = dy.mass_matrix(rc, gait.x_hat[:6])[np.ix_(np.array(RATES) - 6, np.array(RATES) - 6)]
    R = np.linalg.cholesky(H).T
    starts = np.tile(gait.x_hat, (samples, 1))
    starts[:, list(ANGLES_KV)] += scale * span[list(ANGLES_KV)] * xi[:, : len(ANGLES_KV)]
    c = scale * np.sqrt(dK / 2)
    starts[:, list(RATES)] += c * np.linalg.solve(R, xi[:, len(ANGLES_KV) :].T).T
    return starts


def _basin_sample(gait: Gait, start: np.ndarray) -> tuple[str | None, float | None]:
    """Why the start does not return (None: it does), and its last stride's speed (None if it
    fell)."""
    trial = run_trial(gait, start=start)
    last = trial.strides[-1].speed if trial.fall is None and trial.strides else None
    return failure(trial, gait), last


def basin(
    gait: Gait,
    samples: int = BASIN_SAMPLES,
    scale: float = BASIN_SCALE,
    seed: int = 0,
    workers: Workers = None,
) -> dict[str, Any]:
    """The fraction of perturbed starts (:func:`basin_starts`) that return; in a process pool
    of ``workers`` (results in order: the same for any number of workers).

    Parameters
    ----------
    gait
        The MuJoCo gait.
    samples
        The number of starts.
    scale
        Their scale s (in envelopes).
    seed
        The seed of the starts.
    workers
        The pool (see :data:`mjhop.pool.Workers`).

    Returns
    -------
    dict[str, Any]
        ``samples``, ``scale``, ``seed``, ``returned`` (count), ``fraction``, ``failures``
        (kind -> count), ``outcomes`` (per start, why it failed or None) and ``last_speeds``
        (m/s; None if it fell).

    Raises
    ------
    ValueError
        If ``samples`` < 1 or ``scale`` is not positive.
    """
    starts = basin_starts(gait, samples, scale, seed)
    rows = map_ordered(partial(_basin_sample, gait), starts, workers)
    ok = [r[0] is None for r in rows]
    kinds = Counter(r[0].split(":")[0] for r in rows if r[0] is not None)
    return {
        "samples": samples,
        "scale": scale,
        "seed": seed,
        "returned": int(sum(ok)),
        "fraction": float(np.mean(ok)),
        "failures": dict(sorted(kinds.items())),
        "outcomes": [r[0] for r in rows],
        "last_speeds": [r[1] for r in rows],
    }


def trial_indicators(trial: Trial) -> np.ndarray:
    """The :data:`mjhop.analysis.robustness.gsn.INDICATORS` of each stride (rows).

    Parameters
    ----------
    trial
        The run (its toe clearance above its ground).

    Returns
    -------
    numpy.ndarray
        Shape (strides, 4).
    """
    return np.array(
        [[r.period, r.speed * r.period, r.speed, r.toe_apex - trial.ground] for r in trial.strides]
    )


def mujoco_response(gait: Gait, disturbance: str, size: float) -> np.ndarray:
    """dg_k/dw measured in MuJoCo: central differences of runs disturbed by +-size, each
    relative to its own settled gait (the mean of its last 10 of CHECK_RUN strides); rows
    k = 0 .. CHECK_COMPARED - 1.

    Parameters
    ----------
    gait
        The MuJoCo gait.
    disturbance
        ``step`` or ``push``.
    size
        The disturbance size (m or N s).

    Returns
    -------
    numpy.ndarray
        Shape (CHECK_COMPARED, 4); columns: the indicators.

    Raises
    ------
    RuntimeError
        If a run falls or ends before CHECK_RUN strides.
    """
    runs = []
    for w in (size, -size):
        step, push = (w, 0.0) if disturbance == "step" else (0.0, w)
        trial = run_trial(gait, step=step, push=push, strides=CHECK_RUN)
        if trial.fall is not None or len(trial.strides) < CHECK_RUN:
            raise RuntimeError(f"the {disturbance} {w:+g} fell: {trial.fall}")
        g = trial_indicators(trial)
        runs.append(g[:CHECK_COMPARED] - g[-10:].mean(axis=0))
    return (runs[0] - runs[1]) / (2 * size)


def gsn_report(gait: Gait) -> dict[str, Any]:
    """The reference model's GSN per disturbance and indicator, and the MuJoCo check: the
    measured responses' 2-norm over CHECK_COMPARED strides against the linear prediction's.

    Parameters
    ----------
    gait
        The MuJoCo gait.

    Returns
    -------
    dict[str, Any]
        ``indicators``, ``units`` and per disturbance (``step``, ``push``) its unit (``per``),
        ``gsn`` per indicator, ``strides_to_decay`` and the ``check``.

    Raises
    ------
    RuntimeError
        If a MuJoCo check run falls (:func:`mujoco_response`).
    """
    model = ReferenceMap.load(gait.v_d, gait.gains)
    orbit = gsn.reference_orbit(gait.v_d, model, gait.feedback)
    lin = gsn.linear_stride_map(model, orbit, gait.feedback)
    doc: dict[str, Any] = {"indicators": list(gsn.INDICATORS), "units": gsn.UNITS}
    for name, unit in gsn.DISTURBANCES.items():
        predicted = lin.response(name, CHECK_COMPARED)
        measured = mujoco_response(gait, name, CHECK_SIZES[name])
        doc[name] = {
            "per": unit,
            "gsn": _by_indicator(lin.gsn(name)),
            "strides_to_decay": len(lin.response(name)),
            "check": {
                "size": CHECK_SIZES[name],
                "strides": CHECK_COMPARED,
                "reference_linear": _by_indicator(np.linalg.norm(predicted, axis=0)),
                "mujoco_measured": _by_indicator(np.linalg.norm(measured, axis=0)),
                "relative_difference": _by_indicator(
                    np.linalg.norm(measured - predicted, axis=0) / np.linalg.norm(predicted, axis=0)
                ),
                "reference_response": predicted.tolist(),
                "mujoco_response": measured.tolist(),
            },
        }
    return doc


def _by_indicator(values: Sequence[float] | np.ndarray) -> dict[str, float]:
    return {k: float(v) for k, v in zip(gsn.INDICATORS, values, strict=True)}
