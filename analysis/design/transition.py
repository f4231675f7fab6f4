"""Planned speed transitions of the stride feedback (:mod:`mjhop.transition`), by shooting on
MuJoCo's own strides.

For a step of v_d from v_from to v_to (or the standing drop to v_to) the planner seeks the N
corrections du_0 .. du_N-1 (one per input of the feedback, at the N lift-offs after the step)
that put the N-th lift-off on the target orbit x_hat*(v_to) of the feedback file:

    r(z) = (x_hat_N(z) - x_hat*(v_to)) / DEV_SCALE = 0  (the 9 of :data:`TARGET_COORDS`),

with penalty rows that are zero where the plan is admissible: per stride the friction ratio's
excess over FRICTION_LIMIT and the motors' commands beyond ctrlrange (smooth integrals over
the stance, :func:`stance_excess`), and the gain corrections beyond GAIN_LIMIT of their scale.

z the corrections scaled by the inputs' sizes (:func:`mjhop.analysis.design.feedback.u_scale`).
With 5 inputs and N >= 3 the problem has more unknowns than equations; each Newton step takes
a Levenberg-Marquardt step (:func:`_damped_step`), damped until |r| falls, with a small
weight on the size of the corrections so that of the many that reach the orbit it takes
nearly the smallest. J is the
finite-difference Jacobian of the MuJoCo rollout (soft contact, the simulator that runs
the plan: the plan is its own rollout, bit for bit). The rollouts run the transition with the
feedback's gains set to zero (the tracking term then vanishes), so that the planned states
x_hat_plan_k are the rollout's; with the file's gains, a start on the plan's start state
reproduces it exactly (the tracking term is -K 0).

The first guess is the feedback's own corrections along its response to the step (the linear
law, which alone settles in 6-19 strides), so Newton starts where the law already goes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from mjhop.analysis.design.feedback import DEV_SCALE, u_scale
from mjhop.analysis.maps.poincare import SECTION_COORDS
from mjhop.analysis.robustness.step_response import LOADED_FORCE
from mjhop.control import Phase
from mjhop.feedback import StrideFeedback
from mjhop.gait import begin_run
from mjhop.params import N_HAT, Gains, standing_drop
from mjhop.sim import LIFTOFF_GUARD, MAX_STRIDE_TIME, Event, Simulator, Snapshot
from mjhop.transition import DROP, DROP_FIRST_LIFTOFF, Transition

#: The coordinates the plan must put on the orbit: the section's, x_A excepted (cyclic); the
#: contact coordinates z_A, xdot_A, zdot_A are the lift-off's own (zero up to the soft
#: contact's residue, and not controllable: J's smallest singular values, 1e-8 and 4e-4).
TARGET_COORDS = tuple(j for j in SECTION_COORDS if j != 0)
#: The weight on the size of the corrections (scaled): small, so the residual it leaves,
#: about REGULARISATION |z| / sigma_min(J)^2, stays below RESIDUAL_TOL.
REGULARISATION = 1e-7
#: Levenberg-Marquardt: the first damping, and its factors on a failed and a good step.
DAMPING, DAMPING_UP, DAMPING_DOWN = 1.0, 10.0, 3.0
#: The friction ratio a plan keeps below (the MJCF's cone is 1.5; a margin for the tracking).
FRICTION_LIMIT = 1.48
#: The fraction of ctrlrange above which a command counts as excess (a margin for the
#: tracking: the quadratic penalty is flat at its edge).
TORQUE_MARGIN = 0.97
#: The weight of the torque and friction excess rows (squared excess integrals: an excess of
#: 0.05 for 10 ms counts 1). (Ten times more on the friction, measured on 0 -> +0.5 m/s: the
#: plan then stalls further from the orbit, settles in 8 strides instead of 5, and still
#: reaches the cone.)
EXCESS_WEIGHT = FRICTION_WEIGHT = 4e4
#: The largest gain correction, as a fraction of the gain's scale (the gains keep their sign),
#: and the weight of its excess rows.
GAIN_LIMIT, GAIN_WEIGHT = 0.8, 10.0
#: Central-difference step in the scaled corrections z.
FD_STEP = 1e-4
#: Newton stops when the scaled residual's largest entry is below this (x_hat within
#: 1e-3 DEV_SCALE of the orbit, 1e-5 rad and 1e-4 rad/s: the linear law removes the rest).
RESIDUAL_TOL = 1e-3
NEWTON_ITERATIONS = 25
#: Tries (the damping raised each time) of a step before the planner gives up.
LINE_SEARCH = 10


class PlanError(RuntimeError):
    """The shooting cannot start (the message says why)."""


@dataclass(frozen=True)
class Plan:
    """A planned transition and how the shooting went.

    Attributes
    ----------
    transition
        The transition (its states from the final rollout).
    residual
        The largest scaled residual entry at the end (:data:`RESIDUAL_TOL` met if below).
    iterations
        Newton iterations taken.
    history
        The largest scaled residual entry after each iteration, the first guess's first (a
        step is taken where it lowers the residual's norm).
    rows
        The final residual rows: the 9 state rows, N friction, N torque, then the gain rows.
    """

    transition: Transition
    residual: float
    iterations: int
    history: tuple[float, ...]
    rows: list[float]


def _start(sim: Simulator, source: float | str, v_to: float, fb: StrideFeedback) -> None:
    """Put ``sim`` (its feedback set) at the start of the step from source to v_to: from the
    drop by :func:`mjhop.gait.begin_run`; from a speed at the feedback's orbit there,
    corrected there, then v_d stepped (which arms the transition if ``fb`` has one)."""
    if source == DROP:
        begin_run(sim, "drop", v_to)
        return
    v_from = float(source)
    sim.v_d = v_from
    sim.reset(fb.at(v_from)[1])
    sim.apply_feedback()
    sim.v_d = v_to


def first_liftoff(source: float | str) -> int:
    """The lift-off (counted from the run's start) at which a transition from ``source``
    starts: 0 for a step, :data:`~mjhop.transition.DROP_FIRST_LIFTOFF` for the drop.

    Parameters
    ----------
    source
        A speed v_from or ``"drop"``.

    Returns
    -------
    int
        The lift-off's count.
    """
    return DROP_FIRST_LIFTOFF if source == DROP else 0


def response_du(
    fb: StrideFeedback, gains: Gains, source: float | str, v_to: float, strides: int
) -> np.ndarray:
    """The corrections the linear law ``fb`` (without transitions) makes at the first
    ``strides`` lift-offs of its response to the step (the planner's first guess).

    Parameters
    ----------
    fb
        The stride feedback.
    gains
        The gains.
    source
        A speed v_from or ``"drop"``.
    v_to
        The target speed (m/s).
    strides
        How many lift-offs.

    Returns
    -------
    numpy.ndarray
        du, shape (strides, number of inputs).
    """
    law = replace(fb, transitions=())
    sim = Simulator(gains, v_to)
    sim.feedback = law
    if source == DROP:
        sim.v_d = v_to
        sim.reset(standing_drop(sim.params))
    else:
        _start(sim, source, v_to, law)
    out = []
    if source != DROP:
        assert sim.landing.last_du is not None
        out.append(sim.landing.last_du.copy())
    while len(out) < strides:
        sim.run(1)
        assert sim.landing.last_du is not None
        out.append(sim.landing.last_du.copy())
    return np.array(out)


@dataclass(frozen=True)
class Rollout:
    """One run of a transition: the planned states, the lift-off after them, and per stride
    the friction and torque excess (:func:`stance_excess`).

    Attributes
    ----------
    states
        x_hat_plan_k as the feedback sees them, shape (N, 13).
    end
        x_hat_N, shape (13,).
    friction
        Per stride, the friction excess of :func:`stance_excess` (s).
    torque
        Per stride, the torque excess of :func:`stance_excess` (s).
    """

    states: np.ndarray
    end: np.ndarray
    friction: np.ndarray
    torque: np.ndarray


def stance_excess(sim: Simulator, limit: float) -> tuple[float, float] | None:
    """Run one stride (flight by events, the stance step by step) and integrate, smoothly, the
    friction above ``limit`` over the loaded stance and the motors' commands beyond their
    ctrlrange: sum dt w (max(0, |f_t|/f_n - limit))^2 and sum dt sum_i (max(0, |ctrl_i| /
    (TORQUE_MARGIN limit_i) - 1))^2. The weight w ramps from 0 to 1 as f_n goes from half
    LOADED_FORCE to LOADED_FORCE and as the time since touchdown goes from half LIFTOFF_GUARD
    to LIFTOFF_GUARD: the hard thresholds of
    :func:`~mjhop.analysis.robustness.step_response.measured_segment`, which measures the plan,
    made continuous (finite differences then see no jumps) and conservative (whatever that
    measure counts has weight 1).

    Parameters
    ----------
    sim
        A simulator at a lift-off.
    limit
        The friction ratio above which the excess counts.

    Returns
    -------
    tuple or None
        (friction excess, torque excess) in s; None if the hopper fell or no lift-off came.
    """
    m, d = sim.model, sim.data
    limits = np.array(sim.torque_limits)
    force = np.zeros(6)
    fric = torque = 0.0
    t_end = sim.time + MAX_STRIDE_TIME
    while sim.time < t_end:
        if sim.phase is Phase.STANCE:
            event = sim.step()
            over = np.maximum(np.abs(d.ctrl) / (TORQUE_MARGIN * limits) - 1.0, 0.0)
            torque += sim.dt * float(over @ over)
            if sim.phase is Phase.STANCE and d.ncon > 0:
                mujoco.mj_contactForce(m, d, 0, force)
                w = _ramp(2.0 * force[0] / LOADED_FORCE) * _ramp(
                    2.0 * (sim.time - sim.ev.t_touchdown) / LIFTOFF_GUARD
                )
                if w > 0.0:
                    ratio = float(np.hypot(force[1], force[2]) / force[0])
                    fric += sim.dt * w * max(ratio - limit, 0.0) ** 2
        else:
            event = sim.advance(t_end)
        if event is Event.LIFTOFF:
            return fric, torque
        if event is Event.FALL:
            return None
    return None


def _ramp(x: float) -> float:
    """0 below 1, 1 above 2, smooth (C1) in between."""
    t = min(max(x - 1.0, 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


def _placeholder(source: float | str, v_to: float, du: np.ndarray) -> Transition:
    return Transition(source, v_to, du, np.zeros((len(du), N_HAT)))


class Shooter:
    """Rollouts of one transition's corrections on one simulator (the feedback's gains zeroed,
    so that the corrections are du exactly), and their finite-difference Jacobian, which
    restarts each perturbed rollout from the nominal one's lift-off where the perturbed
    correction acts (:meth:`mjhop.sim.Simulator.save`), since the strides before it do not
    change.

    Parameters
    ----------
    fb
        The stride feedback (its nodes, box and orbits).
    gains
        The gains.
    source
        A speed v_from or ``"drop"``.
    v_to
        The target speed (m/s).
    limit
        The friction ratio above which the excess counts.
    """

    def __init__(
        self, fb: StrideFeedback, gains: Gains, source: float | str, v_to: float, limit: float
    ) -> None:
        self.fb, self.source, self.v_to, self.limit = fb, source, v_to, limit
        self.sim = Simulator(gains, v_to)

    def run(self, du: np.ndarray) -> tuple[Rollout, list[Snapshot]] | None:
        """The nominal rollout of ``du`` from the start.

        Parameters
        ----------
        du
            The corrections, shape (N, number of inputs).

        Returns
        -------
        tuple or None
            The rollout and the simulator's state at each of its N lift-offs; None if the
            hopper fell.
        """
        sim, n = self.sim, len(du)
        tr = _placeholder(self.source, self.v_to, du)
        open_fb = replace(self.fb, K=np.zeros_like(self.fb.K), transitions=(tr,))
        sim.feedback = open_fb
        _start(sim, self.source, self.v_to, open_fb)
        if self.source == DROP and stance_excess(sim, self.limit) is None:
            return None  # the drop's own first stride
        out = self._strides(0, n)
        if out is None:
            return None
        states, excess, snaps = out
        return _rollout(states, sim.landing.x_hat_paper(), excess), snaps

    def _strides(
        self, k0: int, n: int
    ) -> tuple[list[np.ndarray], list[tuple[float, float]], list[Snapshot]] | None:
        states: list[np.ndarray] = []
        excess: list[tuple[float, float]] = []
        snaps: list[Snapshot] = []
        for _ in range(k0, n):
            states.append(self.sim.landing.x_hat_paper())
            snaps.append(self.sim.save())
            out = stance_excess(self.sim, self.limit)
            if out is None:
                return None
            excess.append(out)
        return states, excess, snaps

    def rerun(
        self, du: np.ndarray, k0: int, nominal: Rollout, snaps: list[Snapshot]
    ) -> Rollout | None:
        """The rollout of ``du``, which equals the nominal's corrections before lift-off
        ``k0``, from the nominal's state there.

        Parameters
        ----------
        du
            The corrections, shape (N, number of inputs).
        k0
            The first lift-off whose correction differs from the nominal's.
        nominal
            The nominal rollout.
        snaps
            The simulator's state at the nominal's lift-offs (:meth:`run`).

        Returns
        -------
        Rollout or None
            The rollout; None if the hopper fell.
        """
        sim = self.sim
        sim.restore(snaps[k0])
        rs = sim.landing.run_state
        sim.landing.arm_transition(_placeholder(self.source, self.v_to, du), rs.transition_start)
        sim.landing.apply_feedback()
        out = self._strides(k0, len(du))
        if out is None:
            return None
        states, excess, _ = out
        head = [tuple(x) for x in np.column_stack([nominal.friction, nominal.torque])[:k0]]
        return _rollout(
            [*nominal.states[:k0], *states], sim.landing.x_hat_paper(), [*head, *excess]
        )


def _rollout(states: list[np.ndarray], end: np.ndarray, excess: list[Any]) -> Rollout:
    e = np.array(excess, dtype=float).reshape(-1, 2)
    return Rollout(np.array(states), end, e[:, 0], e[:, 1])


def rollout(
    fb: StrideFeedback,
    gains: Gains,
    source: float | str,
    v_to: float,
    du: np.ndarray,
    limit: float = 1.5,
) -> Rollout | None:
    """The run of the transition with corrections ``du`` (the feedback's gains zeroed, so
    that the corrections are du exactly).

    Parameters
    ----------
    fb
        The stride feedback (its nodes, box and orbits).
    gains
        The gains.
    source
        A speed v_from or ``"drop"``.
    v_to
        The target speed (m/s).
    du
        The corrections, shape (N, number of inputs).
    limit
        The friction ratio above which the excess counts.

    Returns
    -------
    Rollout or None
        The run; None if the hopper fell.
    """
    out = Shooter(fb, gains, source, v_to, limit).run(np.asarray(du, dtype=float))
    return None if out is None else out[0]


def plan_transition(
    fb: StrideFeedback,
    gains: Gains,
    source: float | str,
    v_to: float,
    strides: int,
    limit: float = FRICTION_LIMIT,
    progress: Callable[[int, float], None] | None = None,
) -> Plan:
    """Plan the transition from ``source`` to v_to over ``strides`` lift-offs (module
    docstring).

    Parameters
    ----------
    fb
        The stride feedback the transition is for (its orbit x_hat*(v_to) is the target).
    gains
        The gains.
    source
        A speed v_from (m/s) or ``"drop"``.
    v_to
        The target speed (m/s).
    strides
        N, the lift-offs the plan covers.
    limit
        The friction ratio the plan keeps below (a penalty on the excess, with the motors'
        commands beyond ctrlrange and gain corrections beyond GAIN_LIMIT of their scale).
    progress
        Called after each Newton iteration with (iteration, residual).

    Returns
    -------
    Plan
        The transition and the shooting's record.

    Raises
    ------
    PlanError
        Both first guesses fall. (Where no damped step lowers the residual, the shooting
        stops with the plan it has: ``residual`` says how far it got.)
    """
    scale = u_scale(gains, fb.inputs)
    shooter = Shooter(fb, gains, source, v_to, limit)
    rows = _Rows(fb, fb.at(v_to)[1], strides)
    z = (response_du(fb, gains, source, v_to, strides) / scale).ravel()
    now = shooter.run(z.reshape(strides, -1) * scale)
    if now is None:  # the law's own corrections fall: start from none
        z = np.zeros_like(z)
        now = shooter.run(z.reshape(strides, -1) * scale)
    if now is None:
        raise PlanError(f"both first guesses of {source} -> {v_to:+g} m/s fall")
    r = rows(now[0], z)
    history = [float(np.max(np.abs(r)))]
    it, lam = 0, DAMPING
    while history[-1] > RESIDUAL_TOL and it < NEWTON_ITERATIONS:
        it += 1
        J = _jacobian(shooter, rows, z, scale, now, r)
        for _ in range(LINE_SEARCH):
            trial_z = z + _damped_step(J, r, z, lam)
            trial = shooter.run(trial_z.reshape(strides, -1) * scale)
            trial_r = None if trial is None else rows(trial[0], trial_z)
            if trial_r is not None and np.linalg.norm(trial_r) < np.linalg.norm(r):
                lam /= DAMPING_DOWN
                break
            lam *= DAMPING_UP
        else:
            break  # stalled: the best plan so far (its residual says how far it got)
        assert trial is not None and trial_r is not None
        z, now, r = trial_z, trial, trial_r
        history.append(float(np.max(np.abs(r))))
        if progress is not None:
            progress(it, history[-1])
    du = z.reshape(strides, -1) * scale
    return Plan(
        Transition(source, v_to, du, now[0].states), history[-1], it, tuple(history), r.tolist()
    )


class _Rows:
    """The residual rows of a rollout (module docstring): the end state's deviation, the
    friction and torque excess, the gain corrections beyond GAIN_LIMIT."""

    def __init__(self, fb: StrideFeedback, target: np.ndarray, strides: int) -> None:
        self.target, self.strides = target, strides
        self.idx = list(TARGET_COORDS)
        self.gain_cols = np.array([n != "K_v" for n in fb.inputs])

    def __call__(self, run: Rollout, z: np.ndarray) -> np.ndarray:
        zg = np.abs(z.reshape(self.strides, -1)[:, self.gain_cols]).ravel()
        return np.concatenate([
            (run.end - self.target)[self.idx] / DEV_SCALE[self.idx],
            FRICTION_WEIGHT * run.friction,
            EXCESS_WEIGHT * run.torque,
            GAIN_WEIGHT * np.maximum(zg - GAIN_LIMIT, 0.0),
        ])  # fmt: skip


def _damped_step(J: np.ndarray, r: np.ndarray, z: np.ndarray, lam: float) -> np.ndarray:
    """The Levenberg-Marquardt step dz minimising |r + J dz|^2 + lam |dz|^2 + REGULARISATION
    |z + dz|^2: lam keeps the step where the linearisation holds, the small last term picks,
    of the corrections that reach the orbit, the smallest."""
    n = J.shape[1]
    return np.linalg.solve(
        J.T @ J + (lam + REGULARISATION) * np.eye(n), -(J.T @ r) - REGULARISATION * z
    )


def _jacobian(
    shooter: Shooter,
    rows: _Rows,
    z: np.ndarray,
    scale: np.ndarray,
    nominal: tuple[Rollout, list[Snapshot]],
    r: np.ndarray,
) -> np.ndarray:
    """Forward differences of the residual rows in z (FD_STEP), each perturbed rollout from
    the nominal's lift-off where its correction acts; a side that falls takes the backward
    difference."""
    m = len(scale)
    cols = []
    for j in range(len(z)):
        k0 = j // m
        out = None
        for h in (FD_STEP, -FD_STEP):
            e = np.zeros_like(z)
            e[j] = h
            run = shooter.rerun((z + e).reshape(-1, m) * scale, k0, *nominal)
            if run is not None:
                out = (rows(run, z + e) - r) / h
                break
        if out is None:
            raise PlanError(f"both sides of the difference in z[{j}] fall")
        cols.append(out)
    return np.array(cols).T


__all__ = [
    "Plan",
    "PlanError",
    "Rollout",
    "Shooter",
    "first_liftoff",
    "plan_transition",
    "response_du",
    "rollout",
    "stance_excess",
]
