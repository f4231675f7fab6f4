"""Compute the gait table ``assets/orbits.json`` (read by :mod:`mjhop.gait`).

The MuJoCo simulator's periodic orbits for the default gains on a speed grid over
:data:`mjhop.params.SUPPORTED_SPEEDS`, each continued from its neighbour, each lift-off state
shifted along x_A so that x_G = 0 there (x_A is cyclic, so this is the same orbit).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from analysis.mujoco_map import MuJoCoMap
from analysis.orbit import Orbit, periodic_orbit
from mjhop.gait import GaitTable, mjcf_sha256
from mjhop.params import SUPPORTED_SPEEDS, Gains, com_offset_x

#: Grid spacing of the table (m/s).
STEP = 0.05


def default_speeds() -> np.ndarray:
    """The grid over the supported range, both ends included."""
    lo, hi = SUPPORTED_SPEEDS
    n = int(round((hi - lo) / STEP)) + 1
    return np.linspace(lo, hi, n)


def gait_table(
    speeds: np.ndarray | None = None,
    gains: Gains | None = None,
    workers: int | None = None,
    progress: Callable[[Orbit], None] | None = None,
) -> GaitTable:
    """The table for ``speeds`` (default :func:`default_speeds`); orbits continued in order."""
    gains = gains or Gains()
    speeds = default_speeds() if speeds is None else np.asarray(speeds, dtype=float)
    states, periods = [], []
    x0: np.ndarray | None = None
    for v_d in speeds:
        pmap = MuJoCoMap(gains, float(v_d))
        orbit = periodic_orbit(pmap, x0, workers=workers)
        x = orbit.x_hat.copy()
        x[0] = -com_offset_x(pmap.params, x[:6])
        states.append(x)
        periods.append(orbit.info.period)
        x0 = orbit.x_hat
        if progress is not None:
            progress(orbit)
    return GaitTable(
        v_d=speeds,
        x_hat=np.array(states),
        period=np.array(periods),
        mjcf_sha256=mjcf_sha256(),
        gains=gains.as_dict(),
    )
