"""Monodromy DP of a lift-off Poincaré map: central finite differences, or the paper's way.

``monodromy(map, orbit, method)`` returns DP (13 x 13, on x_hat = [q, qdot, K_v]) at the orbit's
lift-off state, and dDP/dP_sigma for eq. (28):

* ``"fd"`` works on any :class:`mjhop.analysis.maps.poincare.PoincareMap`: central differences with
  per-coordinate steps h_j = eps (1 + |x_j|) in the map's ``fd_coords``. For the rigid models
  these are the ten coordinates along the lift-off section
  (:data:`mjhop.analysis.maps.poincare.SECTION_COORDS`) and the columns of z_A, xdot_A, zdot_A are
  left
  zero: the impact fixes these three at every touchdown, so (with the rows or the columns of
  those coordinates zero) they carry the multiplier 0 whatever their columns hold. Soft contact
  perturbs all 13 (see :mod:`mjhop.analysis.maps.poincare`). The perturbed stride maps run in a
  process
  pool; results come back in order, so DP is bit-identical for any number of workers.
* ``"saltation"`` (a map that linearises itself, ``pmap.linearize``: the reference model's
  variational equations (26) and saltation matrices composed as (27), projected onto the
  section, :mod:`mjhop.analysis.maps.reference.variational`).

DP depends on P_sigma only through the K_v jump (22), K_v+ = K_v - P_sigma sigma(x), so
dDP/dP_sigma = -e_Kv grad sigma^T exactly; "fd" takes grad sigma from the same strides'
:attr:`StrideInfo.sigma`.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from mjhop.analysis.maps.poincare import CONTACT_COORDS, K_V, PoincareMap, StrideInfo
from mjhop.params import N_HAT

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
    """DP and dDP/dP_sigma at one lift-off state, how they were obtained and in what time."""

    DP: np.ndarray
    dDP_dPsigma: np.ndarray
    method: str
    seconds: float


def _stride(pmap: PoincareMap, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
    return pmap(x_hat)


_EXECUTOR: list[Executor] = []


@contextlib.contextmanager
def strides_on(executor: Executor) -> Iterator[None]:
    """Within the block, :func:`map_many` sends the strides to ``executor`` (e.g. a Dask
    cluster's, :func:`mjhop.batch.executor`) whatever ``workers`` says; results come back in
    order, so the numbers are the same."""
    _EXECUTOR.append(executor)
    try:
        yield
    finally:
        _EXECUTOR.pop()


def map_many(
    pmap: PoincareMap, states: list[np.ndarray], workers: int | None = None
) -> list[tuple[np.ndarray, StrideInfo]]:
    """pmap on each state, in order: on the executor of :func:`strides_on` if one is set, else
    in-process for one worker, else in a process pool.

    Ctrl-C: the workers ignore SIGINT (killed mid-task they can leave the pool hanging); the
    caller's KeyboardInterrupt cancels the strides not started, lets the running ones finish
    (a stride takes milliseconds) and shuts the workers down before it propagates."""
    if _EXECUTOR:
        return list(_EXECUTOR[-1].map(partial(_stride, pmap), states))
    if workers == 1:
        return [pmap(x) for x in states]
    with ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint) as pool:
        try:
            with _sigint_deferred():  # map submits every stride at once: the workers fork here
                results = pool.map(partial(_stride, pmap), states)
            return list(results)
        except KeyboardInterrupt:
            pool.shutdown(wait=True, cancel_futures=True)
            raise


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Defer a Ctrl-C while the pool forks: one whose handler runs inside an at-fork hook
    (logging's) is printed and dropped by Python. Noted here instead, it is re-raised after.
    Only the main thread runs Python's signal handlers, so only there can one be dropped."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught and callable(previous):
        previous(signal.SIGINT, None)  # the default handler raises KeyboardInterrupt
    elif caught and previous == signal.SIG_DFL:
        signal.raise_signal(signal.SIGINT)


#: Step scale of z_A, xdot_A, zdot_A (perturbed for soft contact only): at a soft lift-off they
#: are ~2e-5 m and a few mm/s, so a step of eps (1 + |x|) would reach half the tiptoe's
#: penetration at eps = 1e-5 and bend the differences (abs(mu) moved by 2e-4 there).
CONTACT_SCALE = 1e-2


def fd_steps(x_hat: np.ndarray, eps: float = FD_EPS) -> np.ndarray:
    """Per-coordinate steps h_j = eps (1 + |x_j|), times CONTACT_SCALE for z_A, xdot_A, zdot_A."""
    h = eps * (1.0 + np.abs(x_hat))
    h[list(CONTACT_COORDS)] *= CONTACT_SCALE
    return h


Stride = tuple[np.ndarray, StrideInfo]


def _fd(
    pmap: PoincareMap, x_hat: np.ndarray, eps: float, workers: int | None, center: bool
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
    otherwise."""
    return "fd" if pmap.linearize is None else "saltation"


def _derivatives(
    pmap: PoincareMap, x_hat: np.ndarray, method: str, workers: int | None, eps: float, center: bool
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
    workers: int | None = None,
    eps: float = FD_EPS,
) -> tuple[np.ndarray, StrideInfo, Monodromy]:
    """P(x_hat), its stride and DP at x_hat by ``method`` ("saltation" or "fd")."""
    stride, mono = _derivatives(pmap, x_hat, method, workers, eps, center=True)
    assert stride is not None
    return stride[0], stride[1], mono


def monodromy(
    pmap: PoincareMap,
    orbit: Orbit,
    method: str = "saltation",
    workers: int | None = None,
    eps: float = FD_EPS,
) -> Monodromy:
    """DP at the orbit's lift-off state by ``method``: "saltation", or "fd" (2 x 10 strides)."""
    return _derivatives(pmap, orbit.x_hat, method, workers, eps, center=False)[1]
