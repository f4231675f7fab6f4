"""The relative periodic orbit of a lift-off Poincaré map, by Newton shooting (Sec. 3.2).

x_A is cyclic (the dynamics and the controller see only x_A - x_G and Pi_A about A), so the gait
is periodic modulo a shift of x_A: P(x*) = x* + s e_xA. x_A is held fixed (the translation
phase); its equation only defines the shift s = P(x)_xA - x_A. The unknowns are the map's
``fd_coords`` other than x_A: for the rigid models the nine other section coordinates (the four
angles, their rates, K_v), whose z_A, xdot_A, zdot_A are zero on the section; for soft contact,
which lifts off with the tiptoe slightly pressed in and moving, those three as well. The
equations are their entries of P(x) - x; the lift-off condition (the phase along the orbit)
holds automatically, since P maps onto the section. The Jacobian, (DP - I) on the unknowns, is
regular as long as no nontrivial multiplier is 1 (P_sigma = 0 makes the K_v direction neutral:
singular).

The start is a settled state: the map iterated from ``x0`` (default: the standing drop) until
the stride-to-stride change is small (0.1 suffices for the paper's cases; if Newton fails from
there, settling continues). The standing drop tracks v_d from its first stride, without the
speed ramp ``mjhop run`` takes; near the ends of the supported range that transient falls, or
leads Newton to states MuJoCo cannot integrate. Where the search from the drop fails, it is
repeated from the gait table's orbit at v_d (:func:`gait_start`; the nearest known orbit,
``assets/orbits.json``): the drop stays the first start, so that every orbit found from it
(the paper's cases among them) is found exactly as before.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mjhop.analysis.floquet.monodromy import Monodromy, default_method, linearize
from mjhop.analysis.maps.poincare import (
    CONTACT_COORDS,
    X_A,
    PoincareMap,
    StrideError,
    StrideInfo,
)
from mjhop.gait import load_gait
from mjhop.params import standing_drop
from mjhop.pool import Workers


class NoOrbitError(RuntimeError):
    """No periodic orbit was found; the message names v_d and the reason.

    Parameters
    ----------
    v_d
        The target speed of the map (m/s).
    reason
        Why, in short (``"fell"``, ``"Newton diverged"``, ...).
    detail
        More about it, appended to the message if not empty.
    """

    def __init__(self, v_d: float, reason: str, detail: str = "") -> None:
        message = f"no periodic orbit at v_d = {v_d:+g} m/s: {reason}"
        super().__init__(message + (f": {detail}" if detail else ""))
        self.v_d = v_d
        self.reason = reason


@dataclass(frozen=True)
class Orbit:
    """A lift-off state x_hat of the relative periodic orbit: P(x_hat) = x_hat + shift e_xA.

    Attributes
    ----------
    v_d
        The target speed of the map (m/s).
    x_hat
        The lift-off state, shape (13,): [q, qdot, K_v].
    shift
        The shift of x_A over one stride (m).
    info
        The stride from x_hat.
    residual
        max abs(P(x_hat) - x_hat - shift e_xA) over all 13 coordinates.
    newton_steps
        The Newton steps taken.
    settle_hops
        The strides iterated to settle before Newton.
    mono
        DP at x_hat where Newton computed it there (the saltation method), else None.
    start
        Where the search started: ``"x0"`` (given), ``"drop"`` (the standing drop) or
        ``"gait"`` (the gait table, :func:`gait_start`).
    """

    v_d: float
    x_hat: np.ndarray
    shift: float
    info: StrideInfo
    residual: float
    newton_steps: int
    settle_hops: int
    mono: Monodromy | None = None
    start: str = "x0"


def _residual(x: np.ndarray, x_next: np.ndarray) -> np.ndarray:
    """P(x) - x - shift e_xA with the shift that zeroes its x_A entry."""
    r = x_next - x
    r[X_A] = 0.0
    return r


def settle(
    pmap: PoincareMap, x0: np.ndarray, settle_tol: float, max_hops: int
) -> tuple[np.ndarray, int]:
    """Iterate the map from x0 until max |P(x) - x| (x_A excluded) <= settle_tol.

    Parameters
    ----------
    pmap
        The lift-off Poincaré map.
    x0
        The start, shape (13,).
    settle_tol
        The stride-to-stride change to settle to.
    max_hops
        The most strides to iterate.

    Returns
    -------
    tuple[numpy.ndarray, int]
        The last state and the strides taken (``max_hops`` if it did not settle).

    Raises
    ------
    StrideError
        If a stride cannot be completed.
    """
    x = np.asarray(x0, dtype=float)
    for hop in range(1, max_hops + 1):
        x_next, _ = pmap(x)
        change = np.abs(_residual(x, x_next)).max()
        x = x_next
        if change <= settle_tol:
            return x, hop
    return x, max_hops


def periodic_orbit(
    pmap: PoincareMap,
    x0: np.ndarray | None = None,
    *,
    method: str | None = None,
    tol: float = 1e-9,
    max_newton: int = 8,
    settle_tols: tuple[float, ...] = (0.1, 1e-3),
    max_hops: int = 300,
    workers: Workers = None,
    retry: bool = False,
) -> Orbit:
    """Newton shooting for the relative periodic orbit of ``pmap`` (see the module docstring).

    The map is iterated from ``x0`` until its stride-to-stride change is below
    ``settle_tols[0]``; if Newton fails from there, settling continues to the next tolerance
    and Newton is tried again.

    Parameters
    ----------
    pmap
        The lift-off Poincaré map.
    x0
        The start, shape (13,): x_hat = [q, qdot, K_v] (None: the standing drop, and if no
        orbit is found from there, the gait table's orbit, :func:`gait_start`).
    method
        The DP Newton uses, ``"saltation"`` or ``"fd"`` (None: the best ``pmap`` supports,
        :func:`~mjhop.analysis.floquet.monodromy.default_method`).
    tol
        The residual (max over the 13 coordinates, modulo the x_A shift) to reach.
    max_newton
        The most Newton steps per attempt.
    settle_tols
        The settling tolerances, tried in turn.
    max_hops
        The most strides of settling in all.
    workers
        Where the strides of ``"fd"`` run (:func:`mjhop.pool.map_ordered`).
    retry
        If no orbit is found from a given ``x0`` (a neighbour's orbit, another model's), search
        again as without it (the drop, then the gait table).

    Returns
    -------
    Orbit
        The lift-off state of the orbit, its shift, stride and residual.

    Raises
    ------
    NoOrbitError
        If the hopper falls, a stride is ill-posed, or Newton diverges or has not reached
        ``tol`` in ``max_newton`` steps.
    ValueError
        If ``settle_tols`` is empty.
    """
    method = method or default_method(pmap)
    search = (method, tol, max_newton, settle_tols, max_hops, workers)
    if x0 is not None:
        try:
            return _search(pmap, np.asarray(x0, dtype=float), "x0", *search)
        except NoOrbitError:
            if not retry:
                raise
    try:
        return _search(pmap, standing_drop(pmap.params), "drop", *search)
    except NoOrbitError as from_drop:
        x_gait = gait_start(pmap)
        if x_gait is None:
            raise
        try:
            return _search(pmap, x_gait, "gait", *search)
        except NoOrbitError as exc:
            raise NoOrbitError(
                pmap.v_d,
                exc.reason,
                f"from the gait table's orbit; from the standing drop: {from_drop.reason}",
            ) from None


def gait_start(pmap: PoincareMap) -> np.ndarray | None:
    """The nearest known orbit as a start for ``pmap``: the gait table's lift-off state at v_d.

    The table (``assets/orbits.json``, :func:`mjhop.gait.load_gait`) holds MuJoCo's
    default-gain orbits over the supported range; v_d is clipped to its range. For a map that
    lifts off with the tiptoe on the ground (the rigid models, whose ``fd_coords`` leave out
    z_A, xdot_A, zdot_A) those three are set to 0. Other gains or springs move the orbit a
    little: it is a start for Newton, not the orbit.

    Parameters
    ----------
    pmap
        The lift-off Poincaré map.

    Returns
    -------
    numpy.ndarray or None
        x_hat, shape (13,), or None if the table cannot be read or does not fit the package's
        MJCF and default gains.
    """
    table = load_gait()
    if table is None:
        return None
    x = table.state(float(np.clip(pmap.v_d, table.v_d[0], table.v_d[-1])))
    x[[j for j in CONTACT_COORDS if j not in pmap.fd_coords]] = 0.0
    return x


def _search(
    pmap: PoincareMap,
    x: np.ndarray,
    start: str,
    method: str,
    tol: float,
    max_newton: int,
    settle_tols: tuple[float, ...],
    max_hops: int,
    workers: Workers,
) -> Orbit:
    """Settle from ``x``, then Newton, as :func:`periodic_orbit` describes."""
    hops = 0
    try:
        for k, settle_tol in enumerate(settle_tols):
            x, n = settle(pmap, x, settle_tol, max_hops - hops)
            hops += n
            try:
                orbit = _newton(pmap, x, hops, method, tol, max_newton, workers)
                return replace(orbit, start=start)
            except NoOrbitError:
                if k == len(settle_tols) - 1:
                    raise
    except StrideError as exc:
        raise NoOrbitError(pmap.v_d, exc.reason, exc.detail) from None
    raise ValueError("settle_tols must not be empty")


def _newton(
    pmap: PoincareMap,
    x: np.ndarray,
    hops: int,
    method: str,
    tol: float,
    max_newton: int,
    workers: Workers,
) -> Orbit:
    """Newton on the map's ``fd_coords`` but x_A (the nine section coordinates for rigid
    contact; twelve for soft contact, whose lift-off leaves z_A, xdot_A, zdot_A free); the
    others are taken from the image. DP is refreshed at every step where it is cheap (the
    saltation method costs about two strides), else only when the residual shrinks less than
    tenfold (a chord step otherwise: finite differences cost 21 or more strides)."""
    idx = [j for j in pmap.fd_coords if j != X_A]
    rest = [j for j in CONTACT_COORDS if j not in idx]
    cheap = method == "saltation"

    mono: Monodromy | None = None

    def newton_matrix(x: np.ndarray) -> tuple[np.ndarray, StrideInfo, np.ndarray]:
        nonlocal mono
        x_next, info, mono = linearize(pmap, x, method, workers)
        return x_next, info, (mono.DP - np.eye(len(x)))[np.ix_(idx, idx)]

    x_next, info, J = newton_matrix(x)
    r = first = float(np.abs(_residual(x, x_next)).max())
    for step in range(1, max_newton + 1):
        x = x.copy()
        x[idx] -= np.linalg.solve(J, _residual(x, x_next)[idx])
        x[rest] = x_next[rest]
        r_old = r
        if cheap:
            x_next, info, J = newton_matrix(x)
        else:
            x_next, info = pmap(x)
        r = float(np.abs(_residual(x, x_next)).max())
        if r <= tol:
            at_x = mono if cheap else None
            return Orbit(pmap.v_d, x, float(x_next[X_A] - x[X_A]), info, r, step, hops, at_x)
        if not np.isfinite(r) or r > 1e3 * first:
            raise NoOrbitError(pmap.v_d, "Newton diverged", f"residual {r:.3g} after {step} steps")
        if not cheap and r > 0.1 * r_old:
            J = newton_matrix(x)[2]
    raise NoOrbitError(
        pmap.v_d, f"no convergence after {max_newton} Newton steps", f"residual {r:.3g}"
    )
