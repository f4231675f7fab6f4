"""Monodromy DP of a lift-off Poincaré map: central finite differences, or the paper's way.

``monodromy(map, orbit, method)`` returns DP (13 x 13, on x_hat = [q, qdot, K_v]) at the orbit's
lift-off state, and dDP/dP_sigma for eq. (28):

* ``"fd"`` works on any :class:`mjhop.analysis.maps.poincare.PoincareMap`: central differences with
  per-coordinate steps h_j = eps (1 + |x_j|) in the map's ``fd_coords``. For the rigid models
  these are the ten coordinates along the lift-off section
  (:data:`mjhop.analysis.maps.poincare.SECTION_COORDS`) and the columns of z_A, xdot_A, zdot_A
  are left zero: the impact fixes these three at every touchdown, so (with the rows or the
  columns of those coordinates zero) they carry the multiplier 0 whatever their columns hold.
  Soft contact perturbs all 13 (see :mod:`mjhop.analysis.maps.poincare`). The perturbed stride
  maps run in a process pool; results come back in order, so DP is bit-identical for any
  number of workers.
* ``"saltation"`` (a map that linearises itself, ``pmap.linearize``: the reference model's
  variational equations (26) and saltation matrices composed as (27), projected onto the
  section, :mod:`mjhop.analysis.maps.reference.variational`).

DP depends on P_sigma only through the K_v jump (22), K_v+ = K_v - P_sigma sigma(x), so
dDP/dP_sigma = -e_Kv grad sigma^T exactly; "fd" takes grad sigma from the same strides'
:attr:`StrideInfo.sigma`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from mjhop.analysis.maps.poincare import CONTACT_COORDS, K_V, PoincareMap, StrideInfo
from mjhop.params import N_HAT
from mjhop.pool import Workers, map_ordered

if TYPE_CHECKING:
    from mjhop.analysis.floquet.orbit import Orbit

#: Relative step of the central differences. On the reference map (tolerance 1e-12), cases
#: A, B, C, max |DP_fd - DP_saltation| / max |DP| is 0.7-2.3e-7 at eps = 1e-7, 0.6-1.8e-8 at
#: 1e-6, 3.5-7.7e-9 at 3e-6, 1.4-2.6e-8 at 1e-5 and 1.4-2.7e-6 at 1e-4 (integration noise
#: below, truncation above).
FD_EPS = 3e-6
METHODS = ("saltation", "fd")


@dataclass(frozen=True)
class Monodromy:
    """DP and dDP/dP_sigma at one lift-off state, how they were obtained and in what time.

    Attributes
    ----------
    DP
        The monodromy, 13 x 13 on x_hat = [q, qdot, K_v].
    dDP_dPsigma
        Its derivative by P_sigma, -e_Kv grad sigma^T (13 x 13, eq. 22).
    method
        ``"saltation"`` or ``"fd"``.
    seconds
        Wall time of the computation (s).
    """

    DP: np.ndarray
    dDP_dPsigma: np.ndarray
    method: str
    seconds: float


def _stride(pmap: PoincareMap, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
    return pmap(x_hat)


def map_many(
    pmap: PoincareMap, states: list[np.ndarray], workers: Workers = None
) -> list[tuple[np.ndarray, StrideInfo]]:
    """pmap on each state, in order, on ``workers``.

    Parameters
    ----------
    pmap
        The lift-off Poincaré map (pickled to the workers).
    states
        Lift-off states, each of shape (13,).
    workers
        :func:`mjhop.pool.map_ordered`'s workers: an executor passed in, a number of local
        processes, or 1 for this process.

    Returns
    -------
    list[tuple[numpy.ndarray, StrideInfo]]
        (x_next, info) of each state's stride, in the order of ``states``.

    Raises
    ------
    StrideError
        If a stride cannot be completed.
    """
    return map_ordered(partial(_stride, pmap), states, workers)


#: Step scale of z_A, xdot_A, zdot_A (perturbed for soft contact only): at a soft lift-off they
#: are ~2e-5 m and a few mm/s, so a step of eps (1 + |x|) would reach half the tiptoe's
#: penetration at eps = 1e-5 and bend the differences (abs(mu) moved by 2e-4 there).
CONTACT_SCALE = 1e-2


def fd_steps(x_hat: np.ndarray, eps: float = FD_EPS) -> np.ndarray:
    """Per-coordinate steps h_j = eps (1 + |x_j|), times CONTACT_SCALE for z_A, xdot_A, zdot_A.

    Parameters
    ----------
    x_hat
        The state differentiated at, shape (13,).
    eps
        The relative step.

    Returns
    -------
    numpy.ndarray
        The steps h, shape (13,).
    """
    h = eps * (1.0 + np.abs(x_hat))
    h[list(CONTACT_COORDS)] *= CONTACT_SCALE
    return h


Stride = tuple[np.ndarray, StrideInfo]


def _fd(
    pmap: PoincareMap, x_hat: np.ndarray, eps: float, workers: Workers, center: bool
) -> tuple[Stride | None, np.ndarray, np.ndarray]:
    """(P(x_hat) if ``center``, DP, grad sigma) by central differences."""
    h = fd_steps(x_hat, eps)
    states = [x_hat] if center else []
    for j in pmap.fd_coords:
        for sign in (1.0, -1.0):
            x = x_hat.copy()
            x[j] += sign * h[j]
            states.append(x)
    results = map_many(pmap, states, workers)
    pairs = results[1:] if center else results
    DP = np.zeros((N_HAT, N_HAT))
    grad_sigma = np.zeros(N_HAT)
    for k, j in enumerate(pmap.fd_coords):
        (x_p, info_p), (x_m, info_m) = pairs[2 * k], pairs[2 * k + 1]
        DP[:, j] = (x_p - x_m) / (2 * h[j])
        grad_sigma[j] = (info_p.sigma - info_m.sigma) / (2 * h[j])
    return (results[0] if center else None), DP, grad_sigma


def default_method(pmap: PoincareMap) -> str:
    """The paper's saltation method where the map can linearise itself, finite differences
    otherwise.

    Parameters
    ----------
    pmap
        The lift-off Poincaré map.

    Returns
    -------
    str
        ``"saltation"`` if ``pmap.linearize`` is not None, else ``"fd"``.
    """
    return "fd" if pmap.linearize is None else "saltation"


def _derivatives(
    pmap: PoincareMap, x_hat: np.ndarray, method: str, workers: Workers, eps: float, center: bool
) -> tuple[Stride | None, Monodromy]:
    start = time.perf_counter()
    x_hat = np.asarray(x_hat, dtype=float)
    stride: Stride | None
    if method == "fd":
        stride, DP, grad_sigma = _fd(pmap, x_hat, eps, workers, center)
    elif method == "saltation":
        if pmap.linearize is None:
            raise ValueError("method 'saltation' needs a map that linearises itself; use 'fd'")
        lin = pmap.linearize(x_hat)
        stride, DP, grad_sigma = (lin.x_next, lin.info), lin.DP, lin.grad_sigma
    else:
        raise ValueError(f"unknown monodromy method {method!r}; choose one of {list(METHODS)}")
    dDP = -np.outer(np.eye(N_HAT)[K_V], grad_sigma)
    return stride, Monodromy(DP, dDP, method, time.perf_counter() - start)


def linearize(
    pmap: PoincareMap,
    x_hat: np.ndarray,
    method: str = "fd",
    workers: Workers = None,
    eps: float = FD_EPS,
) -> tuple[np.ndarray, StrideInfo, Monodromy]:
    """P(x_hat), its stride and DP at x_hat by ``method``.

    Parameters
    ----------
    pmap
        The lift-off Poincaré map.
    x_hat
        The lift-off state, shape (13,).
    method
        ``"saltation"`` or ``"fd"``.
    workers
        Where the strides of ``"fd"`` run (:func:`mjhop.pool.map_ordered`).
    eps
        The relative step of ``"fd"`` (:func:`fd_steps`).

    Returns
    -------
    tuple[numpy.ndarray, StrideInfo, Monodromy]
        P(x_hat) (13,), the stride's :class:`StrideInfo` and DP with dDP/dP_sigma at x_hat.

    Raises
    ------
    ValueError
        If ``method`` is unknown, or ``"saltation"`` for a map that cannot linearise itself.
    StrideError
        If a stride cannot be completed.
    """
    stride, mono = _derivatives(pmap, x_hat, method, workers, eps, center=True)
    assert stride is not None
    return stride[0], stride[1], mono


def monodromy(
    pmap: PoincareMap,
    orbit: Orbit,
    method: str = "saltation",
    workers: Workers = None,
    eps: float = FD_EPS,
) -> Monodromy:
    """DP at the orbit's lift-off state by ``method``: "saltation", or "fd" (2 x 10 strides).

    Parameters
    ----------
    pmap
        The lift-off Poincaré map the orbit is of.
    orbit
        The periodic orbit (its ``x_hat``).
    method
        ``"saltation"`` or ``"fd"`` (two strides per coordinate of ``pmap.fd_coords``).
    workers
        Where the strides of ``"fd"`` run (:func:`mjhop.pool.map_ordered`).
    eps
        The relative step of ``"fd"`` (:func:`fd_steps`).

    Returns
    -------
    Monodromy
        DP and dDP/dP_sigma at the orbit's lift-off state.

    Raises
    ------
    ValueError
        If ``method`` is unknown, or ``"saltation"`` for a map that cannot linearise itself.
    StrideError
        If a stride cannot be completed.
    """
    return _derivatives(pmap, orbit.x_hat, method, workers, eps, center=False)[1]
