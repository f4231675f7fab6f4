"""The observation of ``mjhop/Hopper-v0`` and its optional scaling (``scale_observation=True``).

The raw observation is 14 numbers (15 with ``exclude_current_positions_from_observation=False``,
which prepends x_A). With ``scale_observation=True`` every entry becomes
``(o - centre) / scale``, where centre and scale are the mid-point and half-width of the entry's
range over the periodic gaits of the supported speeds (every MuJoCo step of two strides on each
orbit of ``assets/orbits.json``), rounded: on the gaits every scaled entry lies in about
[-1, 1]. (Alternatively wrap the raw env in ``gymnasium.wrappers.NormalizeObservation``.)

===  ==========  ===================================================  =====  ======  =====
idx  name        meaning                                              unit   centre  scale
===  ==========  ===================================================  =====  ======  =====
0    z_A         tiptoe height                                        m      0.023   0.023
1    th1         foot angle from the horizontal                       rad    2.26    0.17
2    th12        ankle angle (relative)                               rad    -1.03   0.14
3    th23        knee angle (relative)                                rad    0.33    0.14
4    th_r        reaction-wheel angle (relative to the thigh)         rad    0.26    0.55
5    xdot_A      tiptoe horizontal velocity                           m/s    0.21    2.2
6    zdot_A      tiptoe vertical velocity                             m/s    1.0     2.0
7    th1dot      angular velocity of th1                              rad/s  5.3     11.6
8    th12dot     angular velocity of th12                             rad/s  -6.1    12.8
9    th23dot     angular velocity of th23                             rad/s  -3.3    10.3
10   th_rdot     angular velocity of th_r                             rad/s  1.5     6.4
11   phase       0 flight, 1 stance (the simulator's located phase)   -      0.5     0.5
12   K_v         the speed loop's gain (eq. 14), updated at lift-off  m      0.006   0.089
13   v_target    the current target speed                             m/s    0       0.65
===  ==========  ===================================================  =====  ======  =====

x_A (first, when included) is scaled by centre 0, scale 1 m.

Optional entries (``observation_extras=``, any of :data:`OBSERVATION_EXTRAS`, appended after
v_target in the order :data:`OBSERVATION_EXTRAS` lists them, so entries 0-13 keep their
indices):

==================  =============================================  =====  ======  =====
name                meaning                                        unit   centre  scale
==================  =============================================  =====  ======  =====
xdot_G              the CoM's horizontal velocity, now             m/s    0       0.65
stride_speed        the last stride's speed (eq. 18); before the   m/s    0       0.65
                    first stride, the episode's first target
time_since_liftoff  time since the last lift-off (t - t_LO)        s      0.14    0.14
==================  =============================================  =====  ======  =====

Their centres and scales are the supported speeds' half-width and half the shortest gait
period (0.28 s), not fitted to the gaits as the table's are. None is on by default: the
default observation stays the 14 entries that the earlier policies, the tests and the docs
use; the training script (``examples/train_rl.py``) turns on what its runs use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from mjhop.env.termination import Termination
from mjhop.params import N_Q, SUPPORTED_SPEEDS

if TYPE_CHECKING:
    from mjhop.sim import Simulator

#: Bound of the raw observation box for the state entries (x_A excepted) and K_v: far outside
#: the healthy ranges, so only a blown-up state reaches it.
OBS_BOUND = 1e3
#: Raw observation bound for x_A (m).
X_A_BOUND = 1e6

#: (centre, scale) of the entries z_A ... v_target (see the table above).
GAIT_SCALES: tuple[tuple[float, float], ...] = (
    (0.023, 0.023),
    (2.26, 0.17),
    (-1.03, 0.14),
    (0.33, 0.14),
    (0.26, 0.55),
    (0.21, 2.2),
    (1.0, 2.0),
    (5.3, 11.6),
    (-6.1, 12.8),
    (-3.3, 10.3),
    (1.5, 6.4),
    (0.5, 0.5),
    (0.006, 0.089),
    (0.0, 0.65),
)
X_A_SCALE = (0.0, 1.0)
#: The optional observation entries, in the order they are appended.
OBSERVATION_EXTRAS: tuple[str, ...] = ("xdot_G", "stride_speed", "time_since_liftoff")
#: (centre, scale) of the optional entries (see the second table above).
EXTRA_SCALES: dict[str, tuple[float, float]] = {
    "xdot_G": (0.0, 0.65),
    "stride_speed": (0.0, 0.65),
    "time_since_liftoff": (0.14, 0.14),
}
#: Raw lower bound of the optional entries (their upper bound is :data:`OBS_BOUND`).
EXTRA_LOW: dict[str, float] = {
    "xdot_G": -OBS_BOUND,
    "stride_speed": -OBS_BOUND,
    "time_since_liftoff": 0.0,
}


@dataclass(frozen=True)
class ObservationScale:
    """The affine map from the raw observation to the one handed out (identity when off).

    Attributes
    ----------
    centre
        Per-entry centre, shape (14,) or (15,) with x_A, plus one per optional entry.
    scale
        Per-entry scale (half-width), the same shape.
    enabled
        Whether the map applies (``scale_observation=True``); otherwise it is the identity.
    """

    centre: np.ndarray
    scale: np.ndarray
    enabled: bool

    @classmethod
    def for_layout(
        cls, exclude_x: bool, enabled: bool, extras: tuple[str, ...] = ()
    ) -> ObservationScale:
        """The scales of the tables above for a layout.

        Parameters
        ----------
        exclude_x
            Whether the layout leaves out x_A (14 entries; otherwise 15, x_A first).
        enabled
            Whether the scaling is on.
        extras
            The optional entries, in the order of :data:`OBSERVATION_EXTRAS`.

        Returns
        -------
        ObservationScale
            The centres and scales of the layout's entries.
        """
        rows = GAIT_SCALES if exclude_x else (X_A_SCALE, *GAIT_SCALES)
        rows = (*rows, *(EXTRA_SCALES[name] for name in extras))
        table = np.array(rows)
        return cls(table[:, 0], table[:, 1], enabled)

    def apply(self, obs: np.ndarray) -> np.ndarray:
        """The observation handed out (a new array).

        Parameters
        ----------
        obs
            A raw observation, shape (14,) or (15,) plus the optional entries, or a batch of
            them (shape (n, size)).

        Returns
        -------
        numpy.ndarray
            ``(obs - centre) / scale`` when enabled, else a float64 copy of ``obs``.
        """
        if not self.enabled:
            return np.array(obs, dtype=np.float64)
        out: np.ndarray = (obs - self.centre) / self.scale
        return out


class Observer:
    """The raw observation of a simulator's state (:meth:`observe`), its box, and the space and
    layout handed out.

    Parameters
    ----------
    exclude_x
        Whether the observation leaves out x_A (14 entries instead of 15).
    scaled
        Whether :class:`ObservationScale` is on.
    extras
        The optional entries (names of :data:`OBSERVATION_EXTRAS`, in its order; the config
        checks them).
    """

    def __init__(self, exclude_x: bool, scaled: bool, extras: tuple[str, ...] = ()) -> None:
        self.exclude_x = exclude_x
        self.extras = extras
        n_state = 2 * N_Q - int(exclude_x)
        lo, hi = SUPPORTED_SPEEDS
        extra_low = [EXTRA_LOW[name] for name in extras]
        extra_high = [OBS_BOUND] * len(extras)
        low = np.concatenate([np.full(n_state, -OBS_BOUND), [0.0, -OBS_BOUND, lo], extra_low])
        high = np.concatenate([np.full(n_state, OBS_BOUND), [1.0, OBS_BOUND, hi], extra_high])
        if not exclude_x:
            low[0], high[0] = -X_A_BOUND, X_A_BOUND
        self.low, self.high = low, high
        self.i_phase = n_state
        #: the index of v_target (the optional entries follow it)
        self.i_target = n_state + 2
        self.scale = ObservationScale.for_layout(exclude_x, scaled, extras)
        self.space = spaces.Box(self.scale.apply(low), self.scale.apply(high), dtype=np.float64)
        self.structure = {
            "skipped_qpos": int(exclude_x),
            "qpos": N_Q - int(exclude_x),
            "qvel": N_Q,
            "phase": 1,
            "K_v": 1,
            "target_speed": 1,
            **{name: 1 for name in extras},
        }

    def select(self, xdot_G: Any, stride_speed: Any, since: Any) -> list[Any]:
        """The optional entries this observation has, from all three (numbers or arrays).

        Parameters
        ----------
        xdot_G
            The CoM's horizontal velocity (m/s).
        stride_speed
            The last stride's speed (m/s).
        since
            The time since the last lift-off (s).

        Returns
        -------
        list[Any]
            The values of :attr:`extras`, in order.
        """
        values = {"xdot_G": xdot_G, "stride_speed": stride_speed, "time_since_liftoff": since}
        return [values[name] for name in self.extras]

    def observe(
        self, sim: Simulator, target: float, extras: Sequence[float] = ()
    ) -> tuple[np.ndarray, bool]:
        """The raw observation, and whether it is finite and inside the box (checked on Python
        floats: cheaper than numpy reductions on 14 numbers).

        Parameters
        ----------
        sim
            The simulator whose state (qpos, qvel, phase, K_v) is observed.
        target
            The current target speed (m/s), entry 13.
        extras
            The values of the optional entries (:meth:`select`).

        Returns
        -------
        tuple[numpy.ndarray, bool]
            The raw observation, shape (14,) or (15,) plus the optional entries, and whether
            it is finite and inside the raw box.
        """
        d, ev = sim.data, sim.ev
        q, qd = d.qpos.tolist(), d.qvel.tolist()
        return self.observe_values(q, qd, ev.phase, ev.K_v, target, extras)

    def observe_values(
        self,
        q: list[float],
        qd: list[float],
        phase: float,
        K_v: float,
        target: float,
        extras: Sequence[float] = (),
    ) -> tuple[np.ndarray, bool]:
        """:meth:`observe` from the state's numbers.

        Parameters
        ----------
        q
            q (6 numbers).
        qd
            qdot (6 numbers).
        phase
            The phase (0 flight, 1 stance).
        K_v
            The speed loop's K_v (m).
        target
            The current target speed (m/s).
        extras
            The values of the optional entries (:meth:`select`), appended as they are (the
            state's checks cover xdot_G's finiteness through the env's probe).

        Returns
        -------
        tuple[numpy.ndarray, bool]
            The raw observation, and whether it is finite and inside the raw box.
        """
        state = q[1:] if self.exclude_x else list(q)
        state += qd
        K_v = float(K_v)
        checked = state if self.exclude_x else state[1:]
        total = sum(checked) + K_v  # NaN or inf if any entry is
        ok = (
            total - total == 0.0
            and -OBS_BOUND <= min(checked)
            and max(checked) <= OBS_BOUND
            and -OBS_BOUND <= K_v <= OBS_BOUND
        )
        if not self.exclude_x:
            ok = ok and -X_A_BOUND <= q[0] <= X_A_BOUND
        state += (float(phase), K_v, target, *extras)
        return np.array(state), ok

    def fault(self, obs: np.ndarray, x: float) -> Termination:
        """Why an observation that :meth:`observe` found not ok ends the episode: a non-finite
        state or entries outside the box.

        Parameters
        ----------
        obs
            The raw observation.
        x
            A further finiteness probe (the env passes x_G + xdot_G).

        Returns
        -------
        ~mjhop.env.termination.Termination
            ``"simulation_error"`` for a non-finite state, else ``"unhealthy"`` naming the
            entries outside the box.
        """
        if not (np.all(np.isfinite(obs)) and math.isfinite(x)):
            return Termination("simulation_error", "non-finite state")
        bad = np.flatnonzero((obs < self.low) | (obs > self.high))
        return Termination(
            "unhealthy",
            f"observation entries {bad.tolist()} = {obs[bad].tolist()} outside the observation box",
        )

    def clip(self, obs: np.ndarray) -> np.ndarray:
        """A terminal observation, clipped into the box.

        Parameters
        ----------
        obs
            The raw observation.

        Returns
        -------
        numpy.ndarray
            ``obs`` clipped into the raw box (a new array).
        """
        return np.clip(obs, self.low, self.high)
