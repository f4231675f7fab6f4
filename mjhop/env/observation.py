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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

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


@dataclass(frozen=True)
class ObservationScale:
    """The affine map from the raw observation to the one handed out (identity when off).

    Attributes
    ----------
    centre
        Per-entry centre, shape (14,) or (15,) with x_A.
    scale
        Per-entry scale (half-width), the same shape.
    enabled
        Whether the map applies (``scale_observation=True``); otherwise it is the identity.
    """

    centre: np.ndarray
    scale: np.ndarray
    enabled: bool

    @classmethod
    def for_layout(cls, exclude_x: bool, enabled: bool) -> ObservationScale:
        """The scales of the table above for a layout.

        Parameters
        ----------
        exclude_x
            Whether the layout leaves out x_A (14 entries; otherwise 15, x_A first).
        enabled
            Whether the scaling is on.

        Returns
        -------
        ObservationScale
            The centres and scales of the layout's entries.
        """
        rows = GAIT_SCALES if exclude_x else (X_A_SCALE, *GAIT_SCALES)
        table = np.array(rows)
        return cls(table[:, 0], table[:, 1], enabled)

    def apply(self, obs: np.ndarray) -> np.ndarray:
        """The observation handed out (a new array).

        Parameters
        ----------
        obs
            A raw observation, shape (14,) or (15,).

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
    """

    def __init__(self, exclude_x: bool, scaled: bool) -> None:
        self.exclude_x = exclude_x
        n_state = 2 * N_Q - int(exclude_x)
        lo, hi = SUPPORTED_SPEEDS
        low = np.concatenate([np.full(n_state, -OBS_BOUND), [0.0, -OBS_BOUND, lo]])
        high = np.concatenate([np.full(n_state, OBS_BOUND), [1.0, OBS_BOUND, hi]])
        if not exclude_x:
            low[0], high[0] = -X_A_BOUND, X_A_BOUND
        self.low, self.high = low, high
        self.i_phase = n_state
        self.scale = ObservationScale.for_layout(exclude_x, scaled)
        self.space = spaces.Box(self.scale.apply(low), self.scale.apply(high), dtype=np.float64)
        self.structure = {
            "skipped_qpos": int(exclude_x),
            "qpos": N_Q - int(exclude_x),
            "qvel": N_Q,
            "phase": 1,
            "K_v": 1,
            "target_speed": 1,
        }

    def observe(self, sim: Simulator, target: float) -> tuple[np.ndarray, bool]:
        """The raw observation, and whether it is finite and inside the box (checked on Python
        floats: cheaper than numpy reductions on 14 numbers).

        Parameters
        ----------
        sim
            The simulator whose state (qpos, qvel, phase, K_v) is observed.
        target
            The current target speed (m/s), the last entry.

        Returns
        -------
        tuple[numpy.ndarray, bool]
            The raw observation, shape (14,) or (15,), and whether it is finite and inside the
            raw box.
        """
        d, ev = sim.data, sim.ev
        return self.observe_values(d.qpos.tolist(), d.qvel.tolist(), ev.phase, ev.K_v, target)

    def observe_values(
        self, q: list[float], qd: list[float], phase: float, K_v: float, target: float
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
        state += (float(phase), K_v, target)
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
