"""Compute the gait table ``assets/orbits.json`` (read by :mod:`mjhop.gait`).

The MuJoCo simulator's periodic orbits for the default gains on a speed grid over
:data:`mjhop.params.SUPPORTED_SPEEDS`, each continued from its neighbour, each lift-off state
shifted along x_A so that x_G = 0 there (x_A is cyclic, so this is the same orbit). The orbits
are continued outwards from 0 m/s (:func:`mjhop.analysis.floquet.sweep.outwards`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mjhop.analysis.floquet.orbit import Orbit, periodic_orbit
from mjhop.analysis.floquet.sweep import outwards
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.gait import GaitTable, mjcf_sha256
from mjhop.params import SUPPORTED_SPEEDS, Gains, com_offset_x
from mjhop.pool import Workers

#: Grid spacing of the table (m/s).
STEP = 0.05


def default_speeds() -> np.ndarray:
    """The grid over the supported range, both ends included.

    Returns
    -------
    numpy.ndarray
        Speeds (m/s) from the low to the high end of :data:`mjhop.params.SUPPORTED_SPEEDS`,
        :data:`STEP` apart.
    """
    lo, hi = SUPPORTED_SPEEDS
    n = int(round((hi - lo) / STEP)) + 1
    return np.linspace(lo, hi, n)


def gait_table(
    speeds: np.ndarray | None = None,
    gains: Gains | None = None,
    workers: Workers = None,
    progress: Callable[[Orbit], None] | None = None,
) -> GaitTable:
    """The table for ``speeds`` (default :func:`default_speeds`); orbits continued in order.

    Parameters
    ----------
    speeds
        The target speeds v_d (m/s; None: :func:`default_speeds`).
    gains
        The controller gains (None: the default :class:`~mjhop.params.Gains`).
    workers
        Where the strides run (:func:`mjhop.pool.map_ordered`).
    progress
        Called with each orbit as it is found.

    Returns
    -------
    GaitTable
        The orbits' v_d, lift-off states (shifted to x_G = 0), periods, the MJCF's SHA-256
        and the gains, in increasing order of v_d.

    Raises
    ------
    NoOrbitError
        If a speed has no periodic orbit.
    """
    gains = gains or Gains()
    speeds = default_speeds() if speeds is None else np.asarray(speeds, dtype=float)

    def step(v_d: float, x0: np.ndarray | None) -> tuple[Orbit, Orbit]:
        orbit = periodic_orbit(MuJoCoMap(gains, v_d), x0, workers=workers, retry=True)
        if progress is not None:
            progress(orbit)
        return orbit, orbit

    orbits = [orbit for _, orbit in outwards(speeds, step)]
    params = MuJoCoMap(gains, 0.0).params
    states = np.array([o.x_hat for o in orbits])
    states[:, 0] = [-com_offset_x(params, x[:6]) for x in states]
    return GaitTable(
        v_d=np.array([o.v_d for o in orbits]),
        x_hat=states,
        period=np.array([o.info.period for o in orbits]),
        mjcf_sha256=mjcf_sha256(),
        gains=gains.as_dict(),
    )
