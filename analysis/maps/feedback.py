"""The closed loop of the stride feedback (:mod:`mjhop.feedback`) as a Poincaré map.

The state of the closed-loop map is the lift-off state the feedback sees, x_hat_k (K_v after
eq. 22, before the correction). One stride: du_k = sat(-K(v_d) (x_hat_k - x_hat*(v_d))), then
the open-loop stride P(x_hat_k + e_Kv du_Kv; u* + du_gains) of the wrapped map, which ends with
eq. (22) at the next lift-off:

    P_cl(x_hat) = P(x_hat + e_Kv du_Kv(x_hat), gains + du_g(x_hat)).

Its Jacobian where the box does not clip (on the orbit du = 0) is

    DP_cl = A - B K,    A = dP/dx_hat,  B = dP/du = [A e_Kv, dP/d gains],

the K_v column of B being A's own K_v column (du_Kv adds to K_v before the stride). For a map
that linearises itself (the reference model), :attr:`ClosedLoopMap.linearize` takes A from the
saltation DP (eqs. 26-27) and dP/d gains by central finite differences of the stride in each
gain (:func:`gain_jacobian`; the reference stride is not complex-step safe through its event
location), so the closed-loop DP of the reference is "saltation + FD on the gains".

:class:`ClosedLoopMap` wraps any :class:`~mjhop.analysis.maps.poincare.PoincareMap`. MuJoCo's
map runs the same law inside the simulator instead (``MuJoCoMap(..., feedback=...)``, one
simulator for every stride); the two agree bit for bit (tests/analysis/maps).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mjhop.analysis.maps.poincare import K_V, Linearized, PoincareMap, StrideInfo
from mjhop.feedback import StrideFeedback
from mjhop.params import N_HAT, Gains, HopperParams

#: Relative step of the central differences in a gain (h = eps max(|g|, 1)): as the FD
#: monodromy's (mjhop.analysis.floquet.monodromy.FD_EPS).
GAIN_EPS = 3e-6


def gain_step(value: float, eps: float = GAIN_EPS) -> float:
    """The central-difference step in a gain of this value.

    Parameters
    ----------
    value
        The gain's value.
    eps
        The relative step.

    Returns
    -------
    float
        h = eps max(abs(value), 1).
    """
    return eps * max(abs(value), 1.0)


def gain_jacobian(
    pmap: PoincareMap,
    x_hat: np.ndarray,
    names: Sequence[str],
    eps: float = GAIN_EPS,
    stride: Callable[[PoincareMap, list[np.ndarray]], list[tuple[np.ndarray, StrideInfo]]]
    | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """dP/du and d sigma/du at x_hat for the inputs ``names`` ("K_v" or gain names), by central
    differences (K_v perturbs the state, a gain the map's gains).

    Parameters
    ----------
    pmap
        The open-loop map.
    x_hat
        The lift-off state.
    names
        The inputs u.
    eps
        The relative step (:func:`gain_step`; K_v's is eps (1 + |K_v|)).
    stride
        How to run a list of starts on a map (default: one after the other, here).

    Returns
    -------
    tuple of numpy.ndarray
        B (13 x len(names)) and d sigma / du (len(names)).

    Raises
    ------
    StrideError
        A perturbed stride could not be completed.
    """
    run = stride or (lambda m, xs: [m(x) for x in xs])
    B = np.zeros((N_HAT, len(names)))
    ds = np.zeros(len(names))
    x_hat = np.asarray(x_hat, dtype=float)
    for j, name in enumerate(names):
        if name == "K_v":
            h = eps * (1.0 + abs(x_hat[K_V]))
            xs = [x_hat + s * h * np.eye(N_HAT)[K_V] for s in (1.0, -1.0)]
            (xp, ip), (xm, im) = run(pmap, xs)
        else:
            g = getattr(pmap.gains, name)
            h = gain_step(g, eps)
            ((xp, ip),) = run(pmap.with_gains(pmap.gains.with_(**{name: g + h})), [x_hat])
            ((xm, im),) = run(pmap.with_gains(pmap.gains.with_(**{name: g - h})), [x_hat])
        B[:, j] = (xp - xm) / (2 * h)
        ds[j] = (ip.sigma - im.sigma) / (2 * h)
    return B, ds


@dataclass(frozen=True)
class ClosedLinearized:
    """One closed-loop stride with its DP = A - B K and grad sigma (as Linearized).

    Attributes
    ----------
    x_next
        The state at the next lift-off, shape (13,).
    info
        The stride.
    DP
        The closed-loop Jacobian A - B K at x_hat, 13 x 13.
    grad_sigma
        d sigma / d x_hat of the closed loop, shape (13,).
    """

    x_next: np.ndarray
    info: StrideInfo
    DP: np.ndarray
    grad_sigma: np.ndarray


class ClosedLoopMap:
    """The wrapped map ``base`` closed by the stride feedback ``feedback`` (see the module
    docstring); implements :class:`~mjhop.analysis.maps.poincare.PoincareMap` (``gains`` are
    the base's, u_paper; ``with_gains`` changes them and keeps the feedback).

    Parameters
    ----------
    base
        The open-loop map.
    feedback
        The stride feedback law.

    Raises
    ------
    FeedbackError
        The base's v_d lies outside the feedback's nodes.
    """

    def __init__(self, base: PoincareMap, feedback: StrideFeedback) -> None:
        feedback.check(base.v_d)
        self.base = base
        self.feedback = feedback

    @property
    def params(self) -> HopperParams:
        """The mechanical parameters (the base's)."""
        return self.base.params

    @property
    def gains(self) -> Gains:
        """The controller gains u_paper (the base's, before the feedback's correction)."""
        return self.base.gains

    @property
    def v_d(self) -> float:
        """The target speed (m/s, the base's)."""
        return self.base.v_d

    @property
    def fd_coords(self) -> tuple[int, ...]:
        """The coordinates a finite-difference DP perturbs (the base's)."""
        return self.base.fd_coords

    def with_gains(self, gains: Gains) -> ClosedLoopMap:
        """The same closed loop with other gains u_paper.

        Parameters
        ----------
        gains
            The controller gains of the new base map.

        Returns
        -------
        ClosedLoopMap
            The base with these gains, closed by the same feedback.
        """
        return ClosedLoopMap(self.base.with_gains(gains), self.feedback)

    def corrected(self, x_hat: np.ndarray) -> tuple[np.ndarray, PoincareMap, np.ndarray]:
        """The start with K_v corrected, the open-loop map with the corrected gains, du.

        Parameters
        ----------
        x_hat
            The lift-off state the feedback sees, shape (13,).

        Returns
        -------
        tuple
            The start x_hat with du's K_v part added, the base map with the corrected gains
            (the base itself if no gain is an input), and du (saturated).

        Raises
        ------
        FeedbackError
            v_d outside the feedback's nodes.
        """
        du, _ = self.feedback.correction(x_hat, self.v_d)
        dK_v, parts = self.feedback.split(du)
        x = np.array(x_hat, dtype=float)
        x[K_V] += dK_v
        pmap = (
            self.base.with_gains(self.feedback.corrected_gains(self.gains, du))
            if parts
            else (self.base)
        )
        return x, pmap, du

    def __call__(self, x_hat: np.ndarray) -> tuple[np.ndarray, StrideInfo]:
        x, pmap, _ = self.corrected(x_hat)
        return pmap(x)

    @property
    def linearize(self) -> Callable[[np.ndarray], Linearized] | None:
        """DP_cl = A - B K with A from the base's own linearisation and dP/d gains by finite
        differences (:func:`gain_jacobian`); None if the base has none (then DP by FD of the
        closed loop)."""
        if self.base.linearize is None:
            return None
        return self._linearize

    def _linearize(self, x_hat: np.ndarray) -> Linearized:
        x, pmap, _ = self.corrected(x_hat)
        assert pmap.linearize is not None
        lin = pmap.linearize(x)
        fb = self.feedback
        gains = [n for n in fb.inputs if n != "K_v"]
        Bg, dsg = gain_jacobian(pmap, x, gains)
        B = np.zeros((N_HAT, len(fb.inputs)))
        ds = np.zeros(len(fb.inputs))
        for j, name in enumerate(fb.inputs):
            if name == "K_v":
                B[:, j], ds[j] = lin.DP[:, K_V], lin.grad_sigma[K_V]
            else:
                k = gains.index(name)
                B[:, j], ds[j] = Bg[:, k], dsg[k]
        K = closed_loop_K(fb, self.v_d)
        return ClosedLinearized(lin.x_next, lin.info, lin.DP - B @ K, lin.grad_sigma - ds @ K)


def closed_loop_K(feedback: StrideFeedback, v_d: float) -> np.ndarray:
    """K(v_d) as the law applies it: x_A's column zero (x_A is cyclic).

    Parameters
    ----------
    feedback
        The stride feedback law.
    v_d
        The target speed (m/s).

    Returns
    -------
    numpy.ndarray
        K(v_d), len(inputs) x 13, with column 0 zero.

    Raises
    ------
    FeedbackError
        v_d outside the feedback's nodes.
    """
    K = feedback.at(v_d)[0].copy()
    K[:, 0] = 0.0
    return K
