"""Design of the stride feedback (:mod:`mjhop.feedback`): LQR on MuJoCo's own linearisation,
or (``method="minimax"``) the gain robust to both models of :mod:`mjhop.analysis.design.minimax`.

At each node v_d the design finds the open-loop orbit x_hat*(v_d) on MuJoCo (Newton from the
gait table), linearises the lift-off map there by central finite differences,

    A = dP/dx_hat (13 x 13, all coordinates: soft contact),
    B = dP/du = [A e_Kv, dP/d gains]  (:func:`mjhop.analysis.maps.feedback.gain_jacobian`),

and solves the discrete LQR on the twelve coordinates other than x_A (cyclic; its column of K
is zero) with the inputs scaled by their nominal sizes (``u_scale``: K_v in m, a gain by its
value), the state weight on the slow modes only,

    Q = sum_{|mu_i| > slow} w_i w_i^H (real part) + q_floor I,    R = r I,

(w_i the left eigenvectors of A, so Q weighs the modal amplitudes of the slow modes), and
K = S (R + B_s^T P B_s)^-1 B_s^T P A with B_s = B S. The bound on the feedback (robustness to
the model: DESIGN.md's feasibility note found unbounded designs commanding 3-17 times the
nominal gains for 0.01 rad / 0.1 rad/s deviations): the relative input change for the typical
deviations ``DEV_SCALE``, max_i sum_j |K_s[i, j]| dev_j, must be at most ``k_max``; r is
raised by 25 % until it is. The predicted closed loop is DP_cl = A - B K (its multipliers
labelled by :func:`mjhop.analysis.floquet.multipliers.analyse`, the trivial ones excluded as
there); the design is then MEASURED: the finite-difference DP of the closed-loop MuJoCo map,
and the same K on the reference model about its own orbit (saltation A, FD on the gains).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from mjhop.analysis.design import minimax as mm
from mjhop.analysis.floquet.monodromy import Monodromy, linearize, map_many, monodromy
from mjhop.analysis.floquet.multipliers import ANALYSED_COORDS, Floquet, analyse
from mjhop.analysis.floquet.orbit import NoOrbitError, Orbit, periodic_orbit
from mjhop.analysis.maps.feedback import ClosedLoopMap, closed_loop_K, gain_jacobian
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.analysis.maps.poincare import CONTACT_COORDS, K_V, PoincareMap, StrideError
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.feedback import StrideFeedback
from mjhop.gait import GaitTable
from mjhop.params import N_HAT, Gains
from mjhop.pool import Workers

#: The default inputs: DESIGN.md's feasibility note (three inputs stall at 0.62-0.66).
INPUTS = ("K_v", "E0", "P_r", "D_r", "P")
#: Typical lift-off deviations per coordinate of x_hat (m, rad, m/s, rad/s, m) for the bound.
DEV_SCALE = np.array([0.0, 1e-4, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.1, 0.005])
#: The scale of K_v in the design (m): its orbit values are a few cm.
K_V_SCALE = 0.01
#: The saturation box as a fraction of the input's scale (K_v: of K_V_SCALE; E0: of the
#: stance energy margin E0 - E_drop = 20 J, not of E0 itself, hence its own entry).
BOX_FRACTION = 0.5
E0_SCALE = 20.0


def u_scale(gains: Gains, inputs: Sequence[str]) -> np.ndarray:
    """The scale of each input: K_V_SCALE for K_v, E0_SCALE for E0, |gain| otherwise.

    Parameters
    ----------
    gains
        The nominal gains.
    inputs
        The names of u.

    Returns
    -------
    numpy.ndarray
        One scale per input (a gain's at least 1e-9).
    """
    return np.array(
        [
            K_V_SCALE
            if n == "K_v"
            else (E0_SCALE if n == "E0" else max(abs(getattr(gains, n)), 1e-9))
            for n in inputs
        ]
    )


def max_nontrivial_abs(fl: Floquet) -> float:
    """The worst nontrivial |mu| (controlled and internal; translation and structural
    excluded as :func:`~mjhop.analysis.floquet.multipliers.analyse` labels them).

    Parameters
    ----------
    fl
        The labelled multipliers.

    Returns
    -------
    float
        The largest nontrivial abs(mu).
    """
    return fl.max_nontrivial_abs


def floquet_of(DP: np.ndarray, grad_sigma: np.ndarray) -> Floquet:
    """The labelled multipliers of DP (dDP/dP_sigma = -e_Kv grad_sigma^T, eq. 22).

    Parameters
    ----------
    DP
        The Jacobian of the stride map, 13 x 13.
    grad_sigma
        d sigma / d x_hat, shape (13,).

    Returns
    -------
    Floquet
        The multipliers, labelled by :func:`~mjhop.analysis.floquet.multipliers.analyse`.
    """
    return analyse(Monodromy(DP, -np.outer(np.eye(N_HAT)[K_V], grad_sigma), "design", 0.0))


@dataclass(frozen=True)
class Linear:
    """A, B (and d sigma/dx, d sigma/du) at the orbit x_star.

    Attributes
    ----------
    x_star
        The orbit's lift-off state, shape (13,).
    A
        dP/dx_hat, 13 x 13.
    B
        dP/du, 13 x len(inputs) (K_v's column is A's K_v column).
    grad_sigma
        d sigma / d x_hat, shape (13,).
    dsigma_du
        d sigma / du, shape (len(inputs),).
    """

    x_star: np.ndarray
    A: np.ndarray
    B: np.ndarray
    grad_sigma: np.ndarray
    dsigma_du: np.ndarray


def linear_model(
    pmap: PoincareMap, orbit: Orbit, inputs: Sequence[str], workers: Workers = None
) -> Linear:
    """A by central differences of the open-loop map (or saltation where it linearises itself)
    and B = [A e_Kv, dP/d gains] by central differences in the gains.

    Parameters
    ----------
    pmap
        The open-loop map.
    orbit
        Its periodic orbit.
    inputs
        The names of u.
    workers
        Worker processes for the strides.

    Returns
    -------
    Linear
        The linear model at the orbit.
    """
    method = "fd" if pmap.linearize is None else "saltation"
    mono = monodromy(pmap, orbit, method, workers)
    grad_sigma = -mono.dDP_dPsigma[K_V]
    gains = [n for n in inputs if n != "K_v"]
    Bg, dsg = gain_jacobian(pmap, orbit.x_hat, gains, stride=lambda m, xs: map_many(m, xs, workers))
    B = np.zeros((N_HAT, len(inputs)))
    ds = np.zeros(len(inputs))
    for j, n in enumerate(inputs):
        if n == "K_v":
            B[:, j], ds[j] = mono.DP[:, K_V], grad_sigma[K_V]
        else:
            k = gains.index(n)
            B[:, j], ds[j] = Bg[:, k], dsg[k]
    return Linear(orbit.x_hat.copy(), mono.DP, B, grad_sigma, ds)


@dataclass(frozen=True)
class Weights:
    """LQR weights: modes with |mu| > ``slow`` weighed by ``q``, ``q_floor`` on every
    coordinate, ``r`` on the scaled inputs, the bound ``k_max`` on the relative input change
    for the deviations :data:`DEV_SCALE`, the passes that re-aim Q (:func:`lqr`), and the
    target with the bound's limit (:func:`bound_ladder`).

    Parameters
    ----------
    slow
        The modes with abs(mu) above it are weighed in Q.
    q
        The weight of each slow mode.
    q_floor
        The weight on every coordinate.
    r
        The starting weight on the scaled inputs (raised by 25 % until the bound holds).
    k_max
        The bound on the relative input change for the deviations :data:`DEV_SCALE`.
    iterations
        The passes that re-aim Q at the closed loop's slow modes.
    target
        The predicted worst nontrivial abs(mu) a node aims at.
    k_max_limit
        The largest bound :func:`bound_ladder` relaxes k_max to.
    """

    slow: float = 0.1
    q: float = 1.0
    q_floor: float = 1e-4
    r: float = 1e-4
    k_max: float = 4.0
    iterations: int = 30
    #: the predicted worst |mu| a node aims at: where the bound k_max keeps the design above
    #: it, the bound is relaxed along :func:`bound_ladder` (at most k_max_limit)
    target: float = 0.3
    k_max_limit: float = 8.0


def bound_ladder(w: Weights) -> list[float]:
    """The bounds a node tries in turn: k_max, then 1.5 times more up to k_max_limit.

    Parameters
    ----------
    w
        The weights.

    Returns
    -------
    list of float
        The bounds, increasing.
    """
    out = [w.k_max]
    while out[-1] * 1.5 <= w.k_max_limit * (1 + 1e-12):
        out.append(out[-1] * 1.5)
    return out


def lqr(
    lin: Linear, scale: np.ndarray, w: Weights, coords: Sequence[int] = ANALYSED_COORDS
) -> tuple[np.ndarray, float, float]:
    """The bounded LQR gain (see the module docstring), with the state weight re-aimed
    ``w.iterations`` times: each pass adds the left eigenvectors of the closed loop's modes
    still slower than ``w.slow`` to Q (the LQR optimum of one pass leaves other modes slow).

    Parameters
    ----------
    lin
        The linear model.
    scale
        The inputs' scales (:func:`u_scale`).
    w
        The weights.
    coords
        The coordinates the design sees (default: all but the cyclic x_A); K's other columns
        are zero.

    Returns
    -------
    tuple
        K (len(inputs) x 13, zero off ``coords``), the r used, the bound's value at K.
    """
    idx = list(coords)
    A = lin.A[np.ix_(idx, idx)]
    Bs = lin.B[idx] * scale[None, :]
    dev = DEV_SCALE[idx]
    r = w.r
    for _ in range(40):
        Ks = _reweighted(A, Bs, r, w)
        bound = float(np.max(np.abs(Ks) @ dev))
        if bound <= w.k_max:
            break
        r *= 1.25
    K = np.zeros((len(scale), N_HAT))
    K[:, idx] = Ks * scale[:, None]
    return K, r, bound


def _reweighted(A: np.ndarray, Bs: np.ndarray, r: float, w: Weights) -> np.ndarray:
    Q = w.q_floor * np.eye(A.shape[0])
    R = r * np.eye(Bs.shape[1])
    closed = A
    Ks = np.zeros((Bs.shape[1], A.shape[0]))
    for _ in range(w.iterations + 1):
        mu, W = scipy.linalg.eig(closed, left=True, right=False)
        for i in np.flatnonzero(np.abs(mu) > w.slow):
            v = W[:, i] / np.linalg.norm(W[:, i])
            Q = Q + w.q * np.real(np.outer(v.conj(), v))
        Q = 0.5 * (Q + Q.T)
        P = scipy.linalg.solve_discrete_are(A, Bs, Q, R)
        Ks = np.linalg.solve(R + Bs.T @ P @ Bs, Bs.T @ P @ A)
        closed = A - Bs @ Ks
    return Ks


@dataclass
class NodeResult:
    """One node of the design: the orbit, K, the predicted and measured worst |mu|.

    Attributes
    ----------
    v_d
        The node's target speed (m/s).
    x_star
        MuJoCo's open-loop orbit x_hat*, shape (13,); ``None`` without an orbit.
    K
        The feedback gain, len(inputs) x 13; ``None`` without an orbit.
    r
        The LQR input weight used.
    bound
        The bound's value at K (relative input change for :data:`DEV_SCALE`).
    open_mujoco
        The worst nontrivial abs(mu) of MuJoCo's open loop (the paper's controller).
    predicted
        The worst nontrivial abs(mu) predicted by A - B K.
    measured_mujoco
        The worst nontrivial abs(mu) of the FD DP of MuJoCo's closed loop.
    open_reference
        The worst nontrivial abs(mu) of the reference model's open loop (NaN: no orbit).
    reference
        The worst nontrivial abs(mu) of the reference model closed by K (NaN: no orbit).
    predicted_reference
        The minimax design's predicted worst nontrivial abs(mu) of the reference closed loop,
        A_ref - B_ref K (NaN for LQR).
    start
        The start the minimax design came from (``None`` for LQR).
    error
        Why the node was not designed, or ``None``.
    multipliers
        Free-form multiplier data (empty by default; :func:`design_node` does not fill it).
    """

    v_d: float
    x_star: np.ndarray | None = None
    K: np.ndarray | None = None
    r: float = math.nan
    bound: float = math.nan
    open_mujoco: float = math.nan
    predicted: float = math.nan
    measured_mujoco: float = math.nan
    open_reference: float = math.nan
    reference: float = math.nan
    predicted_reference: float = math.nan
    start: str | None = None
    error: str | None = None
    multipliers: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The node as a report row.

        Returns
        -------
        dict
            v_d, the open, predicted and measured worst nontrivial abs(mu) (MuJoCo and the
            reference), the minimax start, the LQR r, the bound and the error; ``None``
            for a number not computed (NaN).
        """
        row: dict[str, Any] = {
            "v_d": self.v_d,
            "paper_max_nontrivial_abs": self.open_mujoco,
            "predicted_max_nontrivial_abs": self.predicted,
            "max_nontrivial_abs": self.measured_mujoco,
            "reference_paper_max_nontrivial_abs": self.open_reference,
            "reference_max_nontrivial_abs": self.reference,
            "predicted_reference_max_nontrivial_abs": self.predicted_reference,
            "start": self.start,
            "lqr_r": self.r,
            "bound": self.bound,
            "error": self.error,
        }
        # NaN (not computed) as null: the report stays strict JSON
        return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()}


#: The design methods of :func:`design_node`.
METHODS = ("lqr", "minimax")


def design_node(
    v_d: float,
    gains: Gains,
    inputs: Sequence[str],
    w: Weights,
    table: GaitTable,
    workers: Workers = None,
    check_reference: bool = True,
    method: str = "lqr",
    delta: float = 0.02,
    previous: np.ndarray | None = None,
    cache: Path | None = None,
) -> NodeResult:
    """Design K at one node and measure it (see the module docstring).

    Parameters
    ----------
    v_d
        The node's target speed (m/s).
    gains
        The nominal gains u_paper.
    inputs
        The names of u.
    w
        The weights; the bound is relaxed along :func:`bound_ladder` until the predicted
        worst abs(mu) (for minimax: of both closed loops) is at most ``w.target``.
    table
        The gait table the orbit's Newton iteration starts from.
    workers
        Worker processes for the strides.
    check_reference
        Whether to apply the same K to the reference model (:func:`reference_check`).
    method
        ``"lqr"`` (MuJoCo's linearisation) or ``"minimax"`` (both models',
        :mod:`mjhop.analysis.design.minimax`).
    delta
        The minimax design's largest abs(rho_mj - rho_ref).
    previous
        A neighbour node's K, one more start for the minimax design.
    cache
        A directory caching the linear models (:func:`node_models`), or ``None``.

    Returns
    -------
    NodeResult
        The node, with ``error`` set (and no K) if MuJoCo (or, for minimax, the reference
        model) has no orbit there.

    Raises
    ------
    ValueError
        An unknown ``method``.
    """
    if method not in METHODS:
        raise ValueError(f"design method {method!r}: expected one of {', '.join(METHODS)}")
    res = NodeResult(v_d)
    scale = u_scale(gains, inputs)
    try:
        lin, ref_lin = node_models(v_d, gains, inputs, table, workers, cache)
    except NoOrbitError as exc:
        res.error = f"no MuJoCo orbit: {exc}"
        return res
    res.x_star = lin.x_star.copy()
    res.open_mujoco = max_nontrivial_abs(floquet_of(lin.A, lin.grad_sigma))
    if method == "lqr":
        _lqr_node(res, lin, scale, w)
    elif ref_lin is None:
        res.error = "no reference orbit"
        return res
    else:
        _minimax_node(res, lin, ref_lin, scale, w, delta, previous)
    assert res.K is not None
    fb = node_feedback(inputs, v_d, res.K, lin.x_star, gains, scale)
    closed = MuJoCoMap(gains, v_d, feedback=fb)
    res.measured_mujoco = max_nontrivial_abs(
        analyse(linearize(closed, lin.x_star, "fd", workers)[2])
    )
    if check_reference:
        res.open_reference, res.reference = reference_check(fb, gains, v_d, lin.x_star)
    return res


#: The fields of a :class:`Linear` in a cache file, each under "mj_" and "ref_".
_LINEAR_FIELDS = ("x_star", "A", "B", "grad_sigma", "dsigma_du")


def node_models(
    v_d: float,
    gains: Gains,
    inputs: Sequence[str],
    table: GaitTable,
    workers: Workers = None,
    cache: Path | None = None,
) -> tuple[Linear, Linear | None]:
    """MuJoCo's linear model (FD) and the reference model's (saltation A, FD in the gains) at
    their orbits at v_d; the reference's is ``None`` where it has no orbit.

    With ``cache`` (a directory) the models are read from ``lin_{v_d:+.2f}.npz`` there if it
    holds this v_d and these inputs, else computed and written there (to iterate a design
    without recomputing the finite differences).

    Parameters
    ----------
    v_d
        The node's target speed (m/s).
    gains
        The nominal gains.
    inputs
        The names of u.
    table
        The gait table MuJoCo's orbit search starts from.
    workers
        Worker processes for MuJoCo's strides.
    cache
        The cache directory, or ``None``.

    Returns
    -------
    tuple
        MuJoCo's :class:`Linear` and the reference's (or ``None``).

    Raises
    ------
    NoOrbitError
        MuJoCo has no orbit at v_d.
    """
    path = None if cache is None else cache / f"lin_{v_d:+.2f}.npz"
    if path is not None and path.exists():
        with np.load(path) as d:
            if abs(float(d["v_d"]) - v_d) < 1e-12 and list(d["inputs"]) == list(inputs):
                mj = Linear(*(d[f"mj_{k}"] for k in _LINEAR_FIELDS))
                ref = Linear(*(d[f"ref_{k}"] for k in _LINEAR_FIELDS)) if "ref_A" in d else None
                return mj, ref
    open_map = MuJoCoMap(gains, v_d)
    lin = linear_model(open_map, periodic_orbit(open_map, table.state(v_d), workers=workers),
                       inputs, workers)  # fmt: skip
    found = reference_orbit(gains, v_d, lin.x_star)
    ref_lin = None if found is None else linear_model(found[0], found[1], inputs, 1)
    if path is not None:
        arrays = {f"{m}_{k}": getattr(model, k) for m, model in (("mj", lin), ("ref", ref_lin))
                  if model is not None for k in _LINEAR_FIELDS}  # fmt: skip
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, v_d=v_d, inputs=np.array(list(inputs)), **arrays)
    return lin, ref_lin


def _lqr_node(res: NodeResult, lin: Linear, scale: np.ndarray, w: Weights) -> None:
    """Bounded LQR on MuJoCo's linearisation, relaxing the bound towards the target."""
    for k_max in bound_ladder(w):
        res.K, res.r, res.bound = lqr(lin, scale, replace(w, k_max=k_max))
        res.predicted = max_nontrivial_abs(
            floquet_of(lin.A - lin.B @ res.K, lin.grad_sigma - lin.dsigma_du @ res.K)
        )
        if res.predicted <= w.target:
            break


def minimax_starts(
    lin: Linear, ref_lin: Linear, scale: np.ndarray, w: Weights, previous: np.ndarray | None
) -> list[tuple[str, np.ndarray]]:
    """The minimax design's starts: LQR (on :data:`~mjhop.analysis.design.minimax.SHARED_COORDS`)
    on MuJoCo's, the reference's and the average linearisation, and a neighbour's K.

    Parameters
    ----------
    lin, ref_lin
        MuJoCo's and the reference model's linear models.
    scale
        The inputs' scales.
    w
        The LQR weights (and the bound).
    previous
        A neighbour node's K, or ``None``.

    Returns
    -------
    list of (str, numpy.ndarray)
        The named starting gains.
    """
    average = Linear(lin.x_star, (lin.A + ref_lin.A) / 2, (lin.B + ref_lin.B) / 2,
                     lin.grad_sigma, lin.dsigma_du)  # fmt: skip
    starts = [
        (name, lqr(model, scale, w, mm.SHARED_COORDS)[0])
        for name, model in (
            ("lqr_mujoco", lin),
            ("lqr_reference", ref_lin),
            ("lqr_average", average),
        )
    ]
    if previous is not None:
        starts.append(("neighbour", previous))
    return starts


def _minimax_node(
    res: NodeResult,
    lin: Linear,
    ref_lin: Linear,
    scale: np.ndarray,
    w: Weights,
    delta: float,
    previous: np.ndarray | None,
) -> None:
    """The minimax design on both linearisations (:func:`mjhop.analysis.design.minimax.minimax`),
    the bound relaxed along :func:`bound_ladder` until the predicted worst abs(mu) of both
    closed loops is at most ``w.target`` (as the LQR design's)."""
    for k_max in bound_ladder(w):
        problem = mm.Problem((lin.A, ref_lin.A), (lin.B, ref_lin.B), scale, DEV_SCALE, k_max,
                             delta)  # fmt: skip
        starts = minimax_starts(lin, ref_lin, scale, replace(w, k_max=k_max), previous)
        best = mm.minimax(problem, starts)
        if best.feasible and best.worst <= w.target:
            break
    res.K, res.bound, res.start = best.K, best.bound, best.start
    res.predicted = max_nontrivial_abs(
        floquet_of(lin.A - lin.B @ best.K, lin.grad_sigma - lin.dsigma_du @ best.K)
    )
    res.predicted_reference = max_nontrivial_abs(
        floquet_of(ref_lin.A - ref_lin.B @ best.K, ref_lin.grad_sigma - ref_lin.dsigma_du @ best.K)
    )


def box(scale: np.ndarray) -> np.ndarray:
    """The saturation box: BOX_FRACTION of each input's scale.

    Parameters
    ----------
    scale
        The inputs' scales (:func:`u_scale`).

    Returns
    -------
    numpy.ndarray
        du_max, one per input.
    """
    return BOX_FRACTION * scale


def node_feedback(
    inputs: Sequence[str],
    v_d: float,
    K: np.ndarray,
    x_star: np.ndarray,
    gains: Gains,
    scale: np.ndarray,
) -> StrideFeedback:
    """A feedback that is K at v_d (two nodes a hair apart around it, both K).

    Parameters
    ----------
    inputs
        The names of u.
    v_d
        The node's target speed (m/s).
    K
        The gain, len(inputs) x 13.
    x_star
        The orbit's lift-off state, shape (13,).
    gains
        The nominal gains (u*).
    scale
        The inputs' scales; the box is :func:`box` of them.

    Returns
    -------
    StrideFeedback
        The law on the nodes v_d -/+ 1e-9.
    """
    h = 1e-9
    fb = StrideFeedback.zero(inputs, (v_d - h, v_d + h), np.array([x_star, x_star]), gains)
    return StrideFeedback(fb.inputs, fb.nodes, np.array([K, K]), fb.x_star, fb.u_star, box(scale))


def reference_orbit(gains: Gains, v_d: float, x0: np.ndarray) -> tuple[ReferenceMap, Orbit] | None:
    """The reference model's open-loop map and orbit at v_d, searched from x0 with its
    contact coordinates zeroed; ``None`` where it has no orbit.

    Parameters
    ----------
    gains
        The nominal gains.
    v_d
        The target speed (m/s).
    x0
        The start of the orbit search (MuJoCo's orbit).

    Returns
    -------
    tuple or None
        The map and its orbit.
    """
    ref = ReferenceMap.load(v_d, gains)
    start = np.array(x0, dtype=float)
    start[list(CONTACT_COORDS)] = 0.0
    try:
        return ref, periodic_orbit(ref, start, workers=1)
    except NoOrbitError:
        return None


def reference_check(
    fb: StrideFeedback, gains: Gains, v_d: float, x0: np.ndarray
) -> tuple[float, float]:
    """The worst nontrivial |mu| of the reference model, open and closed by the same K about
    its own orbit (saltation A, FD on the gains). NaN where it has no orbit.

    Parameters
    ----------
    fb
        The designed feedback (its x_hat* is replaced by the reference's orbit).
    gains
        The nominal gains.
    v_d
        The target speed (m/s).
    x0
        The start of the orbit search (its contact coordinates are zeroed).

    Returns
    -------
    tuple of float
        The open loop's and the closed loop's worst nontrivial abs(mu) (NaN where there is
        no orbit or a closed-loop stride fails).
    """
    found = reference_orbit(gains, v_d, x0)
    if found is None:
        return math.nan, math.nan
    ref, orbit = found
    lin = ref.linearize(orbit.x_hat)
    open_abs = max_nontrivial_abs(floquet_of(lin.DP, lin.grad_sigma))
    own = StrideFeedback(
        fb.inputs, fb.nodes, fb.K, np.array([orbit.x_hat] * len(fb.nodes)), fb.u_star, fb.du_max
    )
    try:
        cl = ClosedLoopMap(ref, own).linearize
        assert cl is not None
        lc = cl(orbit.x_hat)
    except StrideError:
        return open_abs, math.nan
    return open_abs, max_nontrivial_abs(floquet_of(lc.DP, lc.grad_sigma))


def feedback_file(
    nodes: Sequence[NodeResult], inputs: Sequence[str], gains: Gains
) -> StrideFeedback:
    """The feedback of the designed nodes (those with an orbit), box from the inputs' scales.

    Parameters
    ----------
    nodes
        The design's nodes.
    inputs
        The names of u.
    gains
        The nominal gains (u* and the inputs' scales).

    Returns
    -------
    StrideFeedback
        The law on the designed nodes.

    Raises
    ------
    ValueError
        Fewer than two nodes were designed.
    """
    done = [n for n in nodes if n.K is not None and n.x_star is not None]
    if len(done) < 2:
        raise ValueError(f"only {len(done)} node(s) designed; a feedback needs two")
    scale = u_scale(gains, inputs)
    zero = StrideFeedback.zero(
        inputs, [n.v_d for n in done], np.array([n.x_star for n in done]), gains
    )
    K = np.array([n.K for n in done])
    return StrideFeedback(zero.inputs, zero.nodes, K, zero.x_star, zero.u_star, box(scale))


__all__ = [
    "INPUTS",
    "METHODS",
    "Linear",
    "NodeResult",
    "Weights",
    "closed_loop_K",
    "design_node",
    "feedback_file",
    "linear_model",
    "lqr",
    "max_nontrivial_abs",
    "minimax_starts",
    "node_models",
    "reference_check",
    "reference_orbit",
]
