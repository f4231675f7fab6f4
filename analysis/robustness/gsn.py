"""The gait sensitivity norm (Hobbelen and Wisse, IEEE T-RO 23(6), 2007) on the reference model.

The GSN of a gait indicator g for a disturbance w is the 2-norm, over the strides, of the
indicator's response to a unit w through the linearised stride map:
GSN = (sum_k (dg_k / dw)^2)^(1/2). Indicators, one number per stride
(:data:`INDICATORS`): the period T, the step length (x_G advance, speed x T), the mean speed
(x_G advance / T) and the toe clearance (the tiptoe's flight apex above the ground it lands on).

Disturbances, both at stride 0 of the orbit x* (ground at z = 0):

* ``step``: the ground under the tiptoe moves by h for good (touchdown of stride 0 and after at
  z_A = h). E keeps its gravity zero at z = 0 (as in MuJoCo: the controller does not know), so
  the gait after the step is another periodic orbit x*(h), and the response is the transient
  towards it. In coordinates relative to the ground (z_A - h), with A = DP on the nine section
  coordinates other than x_A (the saltation monodromy, eqs. 26-27), b_0 = d x_1 / dh of the
  stride that lands on the step and b = d P_h / dh of the strides on it:
  x*(h) - x* = (I - A)^-1 b h, e_1 = b_0 - (I - A)^-1 b, e_{k+1} = A e_k, and the indicator
  responses are r_0 = d_0 - g_ss and r_k = C A^(k-1) e_1 (C = dg/dx; d_0, d: dg/dh of the
  two strides; g_ss = C (I - A)^-1 b + d, the steady change).
* ``push``: a horizontal impulse p on the upper body (at the hip D) at the CoM apex of stride 0
  (qdot jumps by H^-1 J_D^T p): e_1 = b_p = d x_1 / dp, r_0 = d_p, r_k = C A^(k-1) b_p.

b_0, b, b_p, d_0, d, d_p and C are central differences of the reference stride map; the sum
runs until the response has decayed below :data:`DECAY` of its first value.

With a stride feedback (:mod:`mjhop.feedback`) every stride is the closed loop's
(:class:`~mjhop.analysis.maps.feedback.ClosedLoopMap`): the correction du is made at each
lift-off from the state as the feedback sees it (z_A above z = 0: after a step the feedback,
like E, is not told), A is the closed loop's A - B K, and the orbit is the closed loop's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from mjhop.analysis.floquet.monodromy import FD_EPS, fd_steps
from mjhop.analysis.floquet.orbit import Orbit, periodic_orbit
from mjhop.analysis.maps.feedback import ClosedLoopMap
from mjhop.analysis.maps.poincare import CONTACT_COORDS, SECTION_COORDS, X_A, StrideInfo
from mjhop.analysis.maps.reference.hybrid import stride
from mjhop.analysis.maps.reference.model import ReferenceMap
from mjhop.analysis.maps.reference.variational import linearize
from mjhop.feedback import StrideFeedback

#: The gait indicators, one per stride, and their units.
INDICATORS = ("period", "step_length", "speed", "toe_clearance")
UNITS = {"period": "s", "step_length": "m", "speed": "m/s", "toe_clearance": "m"}
#: The disturbances and their units.
DISTURBANCES = {"step": "m", "push": "N s"}
#: The nine coordinates the linear stride map acts on: the section coordinates but x_A (cyclic).
REDUCED = tuple(j for j in SECTION_COORDS if j != X_A)
Z_A = 1
#: Central-difference steps in h (m) and p (N s): FD_EPS times a scale of each, 1 m (about the
#: leg) and 70 kg x 1 m/s (the hopper's momentum at its fastest gaits).
H_STEP = FD_EPS * 1.0
P_STEP = FD_EPS * 70.0
#: The sum over the strides stops once |A^k e_1| < DECAY |e_1| (or at MAX_STRIDES).
DECAY = 1e-8
MAX_STRIDES = 1000
#: Newton tolerance of the orbit after a step in :func:`brute_force_response`: its error divided
#: by the step size enters the response, so it is held near the map's accuracy (1e-12).
ORBIT_TOL = 1e-11


def indicators(info: StrideInfo, ground: float = 0.0) -> np.ndarray:
    """[T, step length, mean speed, toe clearance] of one stride landing on the ground at h.

    Parameters
    ----------
    info
        The stride.
    ground
        h, the height of the ground it lands on (m).

    Returns
    -------
    numpy.ndarray
        Shape (4,): s, m, m/s, m (:data:`INDICATORS`).
    """
    return np.array([info.period, info.speed * info.period, info.speed, info.toe_apex - ground])


def disturbed_stride(
    model: ReferenceMap,
    x_hat: np.ndarray,
    *,
    lands: float = 0.0,
    push: float = 0.0,
    feedback: StrideFeedback | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One reference stride from x_hat (lifting off the model's ground) that lands on the
    ground at height ``lands`` and is pushed by ``push`` (N s) at the CoM apex; with a stride
    ``feedback``, the closed loop's stride (x_hat corrected at the lift-off first).

    Parameters
    ----------
    model
        The reference map (its ground height: the lift-off's ground).
    x_hat
        The lift-off state, shape (13,).
    lands
        The height of the ground it lands on (m).
    push
        The horizontal impulse at the CoM apex (N s).
    feedback
        The stride feedback (None: the paper's controller).

    Returns
    -------
    tuple[numpy.ndarray, numpy.ndarray]
        The next lift-off state relative to that ground (z_A - lands), shape (13,), and the
        stride's indicators, shape (4,).
    """
    if feedback is not None:
        x_hat, model = corrected(model, x_hat, feedback)
    fields = replace(model.fields, ground=lands)
    rec = stride(fields, x_hat, model.tol, push=push, start_ground=model.ground_height)
    x_next = rec.x_next.copy()
    x_next[Z_A] -= lands
    return x_next, indicators(rec.info, lands)


def corrected(
    model: ReferenceMap, x_hat: np.ndarray, feedback: StrideFeedback
) -> tuple[np.ndarray, ReferenceMap]:
    """The start and the model of a closed-loop stride: x_hat with du's K_v part, the model
    with the corrected gains (:meth:`~mjhop.analysis.maps.feedback.ClosedLoopMap.corrected`).

    Parameters
    ----------
    model
        The open-loop reference map.
    x_hat
        The lift-off state the feedback sees, shape (13,).
    feedback
        The stride feedback.

    Returns
    -------
    tuple
        The corrected start and the reference map with the corrected gains.

    Raises
    ------
    FeedbackError
        The model's v_d lies outside the feedback's nodes.
    """
    x, pmap, _ = ClosedLoopMap(model, feedback).corrected(x_hat)
    assert isinstance(pmap, ReferenceMap)
    return x, pmap


@dataclass(frozen=True)
class LinearStrideMap:
    """The reference stride map linearised at the orbit, on the :data:`REDUCED` coordinates.

    A = DP (saltation), C = dg/dx; per disturbance the first stride's (b_0, d_0) and, for the
    step, the strides' on the new ground (b, d); see the module docstring.

    Attributes
    ----------
    orbit
        The orbit x* it is linearised at.
    A
        DP on :data:`REDUCED`, shape (9, 9).
    C
        dg/dx, shape (4, 9).
    b0
        Per disturbance, d x_1 / dw of the first stride, shape (9,).
    d0
        Per disturbance, dg/dw of the first stride, shape (4,).
    b_step
        b = d P_h / dh of the strides on the new ground, shape (9,).
    d_step
        d = dg/dh of the strides on the new ground, shape (4,).
    """

    orbit: Orbit
    A: np.ndarray
    C: np.ndarray
    b0: dict[str, np.ndarray]
    d0: dict[str, np.ndarray]
    b_step: np.ndarray
    d_step: np.ndarray

    def steady_step(self) -> tuple[np.ndarray, np.ndarray]:
        """(dx*/dh, dg_ss/dh): how the orbit and its indicators move per metre of step.

        Returns
        -------
        tuple[numpy.ndarray, numpy.ndarray]
            dx*/dh, shape (9,), and dg_ss/dh, shape (4,).
        """
        dx = np.linalg.solve(np.eye(len(REDUCED)) - self.A, self.b_step)
        return dx, self.C @ dx + self.d_step

    def response(self, disturbance: str, strides: int | None = None) -> np.ndarray:
        """r_k = dg_k / dw for k = 0, 1, ... (rows; columns: :data:`INDICATORS`), relative to
        the gait after the disturbance.

        Parameters
        ----------
        disturbance
            ``step`` or ``push`` (:data:`DISTURBANCES`).
        strides
            The number of rows (None: until decayed, :data:`DECAY`, at most MAX_STRIDES).

        Returns
        -------
        numpy.ndarray
            Shape (strides, 4), per unit disturbance.

        Raises
        ------
        ValueError
            If ``disturbance`` is not one of :data:`DISTURBANCES`.
        """
        if disturbance not in DISTURBANCES:
            raise ValueError(f"disturbance={disturbance!r}: choose one of {list(DISTURBANCES)}")
        e = self.b0[disturbance].copy()
        r0 = self.d0[disturbance].copy()
        if disturbance == "step":
            dx, dg = self.steady_step()
            e -= dx
            r0 -= dg
        rows, first = [r0], np.linalg.norm(e)
        while len(rows) < (strides or MAX_STRIDES):
            rows.append(self.C @ e)
            if strides is None and np.linalg.norm(e) < DECAY * first:
                break
            e = self.A @ e
        return np.array(rows)

    def gsn(self, disturbance: str, strides: int | None = None) -> np.ndarray:
        """The gait sensitivity norm of each indicator for a unit disturbance.

        Parameters
        ----------
        disturbance
            ``step`` or ``push`` (:data:`DISTURBANCES`).
        strides
            The strides summed (None: until decayed).

        Returns
        -------
        numpy.ndarray
            Shape (4,), per :data:`INDICATORS` (its unit per the disturbance's).

        Raises
        ------
        ValueError
            If ``disturbance`` is not one of :data:`DISTURBANCES`.
        """
        return np.linalg.norm(self.response(disturbance, strides), axis=0)


Stride = tuple[np.ndarray, np.ndarray]


def _central(f: Callable[[float], Stride], step: float) -> tuple[np.ndarray, np.ndarray]:
    """(dx/dw on REDUCED, dg/dw) of the stride f(w) by a central difference."""
    (x_p, g_p), (x_m, g_m) = f(step), f(-step)
    return (x_p - x_m)[list(REDUCED)] / (2 * step), (g_p - g_m) / (2 * step)


def linear_stride_map(
    model: ReferenceMap, orbit: Orbit, feedback: StrideFeedback | None = None
) -> LinearStrideMap:
    """A (saltation), C and the disturbance inputs at the orbit of ``model`` (ground 0); with
    a stride ``feedback``, of the closed loop (A - B K, every stride corrected).

    Parameters
    ----------
    model
        The reference map, its ground at 0.
    orbit
        Its orbit x* (the closed loop's with a feedback).
    feedback
        The stride feedback (None: the paper's controller).

    Returns
    -------
    LinearStrideMap
        The linearised stride map.

    Raises
    ------
    ValueError
        If the model's ground height is not 0.
    """
    if model.ground_height != 0.0:
        raise ValueError(f"ground_height={model.ground_height}: the orbit's ground must be 0")
    x = orbit.x_hat
    idx = list(REDUCED)
    A = _dp(model, x, feedback)[np.ix_(idx, idx)]
    h = fd_steps(x)
    C = np.zeros((len(INDICATORS), len(idx)))
    fb = feedback
    for col, j in enumerate(idx):
        e_j = np.eye(len(x))[j] * h[j]
        g_p = disturbed_stride(model, x + e_j, feedback=fb)[1]
        C[:, col] = (g_p - disturbed_stride(model, x - e_j, feedback=fb)[1]) / (2 * h[j])
    b0_step, d0_step = _central(lambda s: disturbed_stride(model, x, lands=s, feedback=fb), H_STEP)
    b_step, d_step = _central(
        lambda s: disturbed_stride(
            replace(model, ground_height=s), _lifted(x, s), lands=s, feedback=fb
        ),
        H_STEP,
    )
    b_push, d_push = _central(lambda p: disturbed_stride(model, x, push=p, feedback=fb), P_STEP)
    return LinearStrideMap(
        orbit,
        A,
        C,
        {"step": b0_step, "push": b_push},
        {"step": d0_step, "push": d_push},
        b_step,
        d_step,
    )


def _dp(model: ReferenceMap, x_hat: np.ndarray, feedback: StrideFeedback | None) -> np.ndarray:
    """DP at x_hat: the saltation monodromy, or the closed loop's A - B K."""
    if feedback is None:
        return linearize(model, x_hat).DP
    closed = ClosedLoopMap(model, feedback).linearize
    assert closed is not None
    return closed(x_hat).DP


def _lifted(x_hat: np.ndarray, h: float) -> np.ndarray:
    """x_hat moved up by h (a lift-off from the ground at h)."""
    x = x_hat.copy()
    x[Z_A] += h
    return x


def reference_orbit(
    v_d: float, model: ReferenceMap | None = None, feedback: StrideFeedback | None = None
) -> Orbit:
    """The reference model's orbit at v_d (default gains unless ``model`` is given); with a
    stride ``feedback``, the closed loop's, from the feedback's x_hat*(v_d) (its contact
    coordinates zeroed: at the rigid model's lift-off the tiptoe is at z_A = 0 and at rest).

    Parameters
    ----------
    v_d
        Target speed (m/s).
    model
        The reference map (None: the default gains' at v_d).
    feedback
        The stride feedback (None: the paper's controller).

    Returns
    -------
    Orbit
        The orbit (:func:`mjhop.analysis.floquet.orbit.periodic_orbit`).

    Raises
    ------
    NoOrbitError
        If no orbit is found.
    FeedbackError
        v_d lies outside the feedback's nodes.
    """
    model = model or ReferenceMap.load(v_d)
    if feedback is None:
        return periodic_orbit(model)
    x0 = feedback.at(v_d)[1].copy()
    x0[list(CONTACT_COORDS)] = 0.0
    return periodic_orbit(ClosedLoopMap(model, feedback), x0, retry=True)


def brute_force_response(
    model: ReferenceMap,
    orbit: Orbit,
    disturbance: str,
    size: float,
    strides: int,
    feedback: StrideFeedback | None = None,
) -> np.ndarray:
    """dg_k/dw by central differences of the nonlinear map iterated ``strides`` strides after a
    disturbance of +-size, each relative to the gait after it (for the step: the orbit on the
    ground at +-size, found anew by Newton).

    Parameters
    ----------
    model
        The reference map, its ground at 0.
    orbit
        Its orbit x*.
    disturbance
        ``step`` or ``push`` (:data:`DISTURBANCES`).
    size
        The disturbance size (m or N s).
    strides
        The strides iterated.
    feedback
        The stride feedback (None: the paper's controller).

    Returns
    -------
    numpy.ndarray
        Shape (strides, 4), per unit disturbance.

    Raises
    ------
    ValueError
        If ``disturbance`` is not one of :data:`DISTURBANCES`.
    """
    if disturbance not in DISTURBANCES:
        raise ValueError(f"disturbance={disturbance!r}: choose one of {list(DISTURBANCES)}")
    runs = []
    for w in (size, -size):
        lands, push = (w, 0.0) if disturbance == "step" else (0.0, w)
        on = replace(model, ground_height=lands)
        x, g = disturbed_stride(model, orbit.x_hat, lands=lands, push=push, feedback=feedback)
        rows = [g]
        for _ in range(strides - 1):
            x, g = disturbed_stride(on, _lifted(x, lands), lands=lands, feedback=feedback)
            rows.append(g)
        if disturbance == "step":
            loop = on if feedback is None else ClosedLoopMap(on, feedback)
            settled = periodic_orbit(loop, _lifted(orbit.x_hat, lands), tol=ORBIT_TOL)
            steady = indicators(settled.info, lands)
        else:
            steady = indicators(orbit.info)
        runs.append(np.array(rows) - steady)
    return (runs[0] - runs[1]) / (2 * size)
