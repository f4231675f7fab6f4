"""The tasks of ``mjhop/Hopper-v0`` (``task=``): what changes during an episode.

* ``track``: the target speed is fixed for the episode (drawn from ``target_speed`` at reset).
* ``schedule``: at every lift-off the target moves, with probability :data:`SWITCH_PROBABILITY`
  (a new target every 10 strides on average), to a speed drawn uniformly within
  :data:`MAX_TARGET_STEP` of the current one, inside ``target_speed`` (default
  :data:`SCHEDULE_RANGE`). The paper's speed loop converges by about 0.85 per stride, so a
  policy that sees the target (observation 13) can track a change faster.
* ``push``: horizontal impulses on the upper body (``Simulator.apply_impulse``) at exponential
  intervals of mean :data:`PUSH_INTERVAL`, the first after :data:`PUSH_DELAY`; each changes the
  CoM speed by ``U(-PUSH_SPEED, PUSH_SPEED)`` (the impulse is that times the hopper's mass).
* ``terrain``: at every lift-off, with probability :data:`STEP_PROBABILITY`, the ground under
  the next touchdown steps by ``U(-GROUND_STEP, GROUND_STEP)``, staying within
  :data:`GROUND_RANGE` (``Simulator.ground_height``: the touchdown is event-located at
  z_A = h). The policy is not told the height (a blind task).

The draws use the env's ``np_random``: the same seed gives the same episode.
"""

from __future__ import annotations

import math

import numpy as np

from mjhop.sim import Simulator

#: Default target range (m/s) of ``schedule``: with the zero action (the paper's controller), a
#: target step onto +-0.65 falls from 0.22 and from 0.43 m/s (measured, 25 strides from the
#: orbit), while steps of up to 0.45 m/s inside +-0.45 settle.
SCHEDULE_RANGE = (-0.45, 0.45)
#: Largest target change (m/s) of ``schedule`` at one lift-off.
MAX_TARGET_STEP = 0.3
#: Probability of a target change at a lift-off (``schedule``).
SWITCH_PROBABILITY = 0.1
#: Mean time (s) between pushes, the delay (s) before the first, the largest CoM speed change.
PUSH_INTERVAL = 1.0
PUSH_DELAY = 0.5
PUSH_SPEED = 0.3
#: ``terrain``: probability of a ground step at a lift-off, its largest size (m), the range (m).
STEP_PROBABILITY = 0.5
GROUND_STEP = 0.03
GROUND_RANGE = (-0.1, 0.1)


def _within(rng: np.random.Generator, centre: float, step: float, lo: float, hi: float) -> float:
    return float(rng.uniform(max(lo, centre - step), min(hi, centre + step)))


class Task:
    """``track``, and the hooks the other tasks override. ``next_time`` is the simulated time
    (s) of the next timed disturbance (inf: none).

    Parameters
    ----------
    target_range
        The ``(low, high)`` target speed range (m/s), ``target_speed`` of the config.
    """

    name = "track"

    def __init__(self, target_range: tuple[float, float]) -> None:
        self.target_range = target_range
        self.next_time = math.inf

    def reset(self, rng: np.random.Generator, sim: Simulator) -> None:
        """Start an episode; called before the simulator's reset (episodes start at t = 0).

        Parameters
        ----------
        rng
            The env's ``np_random``.
        sim
            The simulator.
        """

    def on_liftoff(self, rng: np.random.Generator, sim: Simulator, target: float) -> float:
        """The target after a lift-off.

        Parameters
        ----------
        rng
            The env's ``np_random``.
        sim
            The simulator, at the lift-off.
        target
            The current target speed (m/s).

        Returns
        -------
        float
            The target speed for the next stride (m/s); here ``target`` unchanged.
        """
        return target

    def fire(self, rng: np.random.Generator, sim: Simulator) -> None:
        """The timed disturbance due at ``next_time``; schedules the next one.

        Parameters
        ----------
        rng
            The env's ``np_random``.
        sim
            The simulator, paused at ``next_time``.
        """


class Schedule(Task):
    """``schedule``: the target moves at some lift-offs (see the module docstring)."""

    name = "schedule"

    def on_liftoff(self, rng: np.random.Generator, sim: Simulator, target: float) -> float:
        """The target after a lift-off: with probability :data:`SWITCH_PROBABILITY` a new one.

        Parameters
        ----------
        rng
            The env's ``np_random``.
        sim
            The simulator, at the lift-off.
        target
            The current target speed (m/s).

        Returns
        -------
        float
            ``target``, or a speed drawn uniformly within :data:`MAX_TARGET_STEP` of it inside
            the target range (m/s).
        """
        if rng.uniform() >= SWITCH_PROBABILITY:
            return target
        return _within(rng, target, MAX_TARGET_STEP, *self.target_range)


class Push(Task):
    """``push``: horizontal impulses on the upper body at exponential intervals."""

    name = "push"

    def reset(self, rng: np.random.Generator, sim: Simulator) -> None:
        """Schedule the first push: :data:`PUSH_DELAY` plus an exponential interval.

        Parameters
        ----------
        rng
            The env's ``np_random``.
        sim
            The simulator.
        """
        self.next_time = PUSH_DELAY + float(rng.exponential(PUSH_INTERVAL))

    def fire(self, rng: np.random.Generator, sim: Simulator) -> None:
        """Push: a CoM speed change ``U(-PUSH_SPEED, PUSH_SPEED)``; schedule the next push.

        Parameters
        ----------
        rng
            The env's ``np_random``.
        sim
            The simulator, paused at ``next_time``; the impulse (the speed change times its
            mass) is applied to it.
        """
        sim.apply_impulse(sim.mass * float(rng.uniform(-PUSH_SPEED, PUSH_SPEED)))
        self.next_time = sim.time + float(rng.exponential(PUSH_INTERVAL))


class Terrain(Task):
    """``terrain``: ground steps under the next touchdown at some lift-offs (blind)."""

    name = "terrain"

    def reset(self, rng: np.random.Generator, sim: Simulator) -> None:
        """Level the ground: ``sim.ground_height = 0``.

        Parameters
        ----------
        rng
            The env's ``np_random``.
        sim
            The simulator.
        """
        sim.ground_height = 0.0

    def on_liftoff(self, rng: np.random.Generator, sim: Simulator, target: float) -> float:
        """With probability :data:`STEP_PROBABILITY`, step the ground under the next touchdown.

        Parameters
        ----------
        rng
            The env's ``np_random``.
        sim
            The simulator, at the lift-off; its ``ground_height`` moves by up to
            :data:`GROUND_STEP`, inside :data:`GROUND_RANGE`.
        target
            The current target speed (m/s).

        Returns
        -------
        float
            ``target`` unchanged.
        """
        if rng.uniform() < STEP_PROBABILITY:
            sim.ground_height = _within(rng, sim.ground_height, GROUND_STEP, *GROUND_RANGE)
        return target


TASK_TYPES: dict[str, type[Task]] = {t.name: t for t in (Task, Schedule, Push, Terrain)}
