"""Pseudo-arclength continuation of the fixed points of a parametrised map u -> P(u, p).

A :class:`Family` evaluates, at (u, p), the residual F(u, p) = P(u, p) - u (n numbers), its
Jacobians F_u (n x n) and F_p (n), the nontrivial multipliers of the fixed point (eigenvalues
of P_u that decide its stability; a family leaves out multipliers fixed by construction, such
as the hopper's structural zeros) and its *margins*: named numbers that stay positive while
the fixed point is admissible (the hopper's tiptoe apex, say). A family raises
:class:`BranchEnd` where the map cannot be evaluated at all (a stride that is ill-posed).

The branch is the curve F(u, p) = 0 in z = (u, p / p_scale) (``p_scale`` makes the parameter
commensurate with the state). From a point z_k with unit tangent t_k (the null vector of
[F_u, F_p p_scale], oriented along t_{k-1}):

* predictor: z = z_k + ds t_k;
* corrector: Newton on F(u, p) = 0, t_k . (z - z_k - ds t_k) = 0 (Keller's arclength
  condition), a chord method (the previous point's Jacobian, improved by Broyden's rank-one
  update after each step and refreshed when the residual shrinks less than tenfold); the
  accepted point is evaluated with its own Jacobian;
* step control: ds grows by 1.5 after a corrector of at most
  :attr:`ContinuationSettings.fast_newton` steps, shrinks by 0.7 after more than fast_newton + 2,
  and is scaled (by 0.1 to 1.5) so that the tangent would turn by 0.8 acos(min_cos) over the next
  step, taking the turn to grow with the step; the step is retried shorter (at most half) when the
  corrector fails or the tangent turns by more than acos(min_cos); the branch ends when ds falls
  below ds_min;
* folds need no special treatment: the tangent's p-component changes sign and the branch
  turns back.

The branch ends at the ends of the parameter interval (the crossing point is corrected at the
end value), where a margin reaches 0 or the map stops being evaluable (both located by
bisection along the arclength to ``p_tol`` in the parameter), or where the step control gives
up. A failure of the map during a step (at the predictor or at a Newton iterate, which may be
far off the branch) only starts the bisection: if half the step succeeds, the failure was the
corrector's and the branch goes on with shorter steps; the reason a branch end is given is
the failure at the located end, confirmed by one more trial from the last good point.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from mjhop.messages import plain


@dataclass(frozen=True)
class Evaluation:
    """The family at one (u, p): F, F_u, F_p (None when not asked for), multipliers, margins
    (a branch ends where one reaches 0), events (their zeros are located and reported, the
    branch goes on), and the family's own record of the point (``data``, for reports).

    Attributes
    ----------
    residual
        F(u, p) = P(u, p) - u, shape (n,).
    F_u
        dF/du, shape (n, n) (None when not asked for).
    F_p
        dF/dp, shape (n,) (None when not asked for).
    multipliers
        The nontrivial multipliers (complex eigenvalues of P_u).
    margins
        Name -> value; the branch ends where one reaches 0.
    events
        Name -> value; their zeros are located and reported, the branch goes on.
    data
        The family's own record of the point, for reports.
    """

    residual: np.ndarray
    F_u: np.ndarray | None
    F_p: np.ndarray | None
    multipliers: np.ndarray
    margins: Mapping[str, float] = field(default_factory=dict)
    events: Mapping[str, float] = field(default_factory=dict)
    data: Any = None


class BranchEnd(RuntimeError):
    """The map cannot be evaluated at this (u, p); ``reason`` names why (e.g. a hybrid event).

    Parameters
    ----------
    reason
        Why, in a few words (kept as the attribute ``reason``).
    detail
        More of the story, appended to the message.
    """

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(reason + (f": {detail}" if detail else ""))
        self.reason = reason


class OutsideDomain(BranchEnd):
    """The parameter (or state) is outside the map's domain (e.g. a nonphysical value). At a
    predictor it ends the branch; at a corrector iterate it is the corrector's divergence."""


class NotConverged(RuntimeError):
    """The corrector did not converge (the step is retried shorter)."""


class Family(Protocol):
    """Fixed points of u -> P(u, p) (see the module docstring)."""

    @property
    def dim(self) -> int:
        """n, the number of unknowns u."""
        ...

    def evaluate(self, u: np.ndarray, p: float, derivatives: bool = True) -> Evaluation:
        """The family at (u, p).

        Parameters
        ----------
        u
            The unknowns, shape (n,).
        p
            The parameter.
        derivatives
            Compute F_u and F_p (else they are None).

        Returns
        -------
        Evaluation
            F, its Jacobians, the multipliers, margins and events at (u, p).

        Raises
        ------
        BranchEnd
            Where the map cannot be evaluated (:class:`OutsideDomain` outside its domain).
        """
        ...

    def doubled(self) -> Family:
        """The family of P o P (its fixed points are P's period-2 points).

        Returns
        -------
        Family
            The family of P o P.
        """
        ...


@dataclass(frozen=True)
class ContinuationSettings:
    """Step control and tolerances. ``ds`` etc. are arclengths in z = (u, p / p_scale);
    ``tol`` bounds max |F| at an accepted point; ``p_tol`` is the location accuracy (in p) of
    bifurcations and branch ends; ``dp_max`` caps |dp| per step (None: no cap).

    Attributes
    ----------
    ds
        The first step's arclength.
    ds_min
        The smallest step; the branch ends when the step control goes below it.
    ds_max
        The largest step.
    p_scale
        The parameter's scale: z = (u, p / p_scale).
    dp_max
        The cap on ``|dp|`` per step (None: no cap).
    tol
        The bound on ``max |F|`` at an accepted point.
    p_tol
        The location accuracy (in p) of bifurcations and branch ends.
    max_newton
        The most corrector steps before a step is retried shorter.
    fast_newton
        A corrector of at most this many steps grows the next step by 1.5 (more than
        fast_newton + 2 shrink it by 0.7).
    min_cos
        The smallest cosine between consecutive tangents; a larger turn retries the step.
    max_points
        The most points of a branch.

    Raises
    ------
    ValueError
        If ds, ds_min, ds_max, p_scale, tol or p_tol is not finite and positive, or
        ds_min <= ds <= ds_max does not hold.
    """

    ds: float = 0.02
    ds_min: float = 1e-6
    ds_max: float = 0.1
    p_scale: float = 1.0
    dp_max: float | None = None
    tol: float = 1e-10
    p_tol: float = 1e-6
    max_newton: int = 8
    fast_newton: int = 4
    min_cos: float = 0.98
    max_points: int = 400

    def __post_init__(self) -> None:
        for name in ("ds", "ds_min", "ds_max", "p_scale", "tol", "p_tol"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"continuation setting {name}={plain(value)} must be positive")
        if not self.ds_min <= self.ds <= self.ds_max:
            raise ValueError(f"need ds_min <= ds <= ds_max, got {self.ds_min}, {self.ds}, "
                             f"{self.ds_max}")  # fmt: skip


@dataclass(frozen=True)
class Point:
    """An accepted point of a branch: u, p, the unit tangent in z, its evaluation, the corrector
    steps it took and the arclength ``ds`` from the previous point along that point's tangent.

    Attributes
    ----------
    u
        The unknowns, shape (n,).
    p
        The parameter.
    tangent
        The unit tangent in z = (u, p / p_scale), shape (n + 1,).
    ev
        The family's evaluation at (u, p), with derivatives.
    newton_steps
        The corrector steps it took.
    ds
        The arclength from the previous point along that point's tangent.
    """

    u: np.ndarray
    p: float
    tangent: np.ndarray
    ev: Evaluation
    newton_steps: int
    ds: float = 0.0

    def z(self, p_scale: float) -> np.ndarray:
        """The point in z = (u, p / p_scale).

        Parameters
        ----------
        p_scale
            The parameter's scale.

        Returns
        -------
        numpy.ndarray
            Shape (n + 1,).
        """
        return np.append(self.u, self.p / p_scale)


@dataclass(frozen=True)
class Branch:
    """The accepted points in order, why the branch ended, the family's period (1: P itself;
    2: P o P) and the parameter bounds it was followed within.

    Attributes
    ----------
    points
        The accepted points in order.
    end
        Why the branch ended (with the p where it did).
    period
        The family's period (1: P itself; 2: P o P).
    bounds
        The parameter bounds (low, high) it was followed within.
    """

    points: list[Point]
    end: str
    period: int = 1
    bounds: tuple[float, float] = (-np.inf, np.inf)


def _augmented(ev: Evaluation, p_scale: float) -> np.ndarray:
    assert ev.F_u is not None and ev.F_p is not None
    return np.column_stack([ev.F_u, ev.F_p * p_scale])


def tangent(ev: Evaluation, p_scale: float, orient: np.ndarray) -> np.ndarray:
    """Unit null vector of [F_u, F_p p_scale], with positive component along ``orient``.

    Parameters
    ----------
    ev
        An evaluation with derivatives.
    p_scale
        The parameter's scale.
    orient
        The direction the tangent is oriented along, shape (n + 1,).

    Returns
    -------
    numpy.ndarray
        The unit tangent in z, shape (n + 1,).

    Raises
    ------
    NotConverged
        If the tangent is not finite (a singular augmented Jacobian).
    """
    A = np.vstack([_augmented(ev, p_scale), orient])
    rhs = np.zeros(len(orient))
    rhs[-1] = 1.0
    t = np.linalg.solve(A, rhs)
    if not np.all(np.isfinite(t)):
        raise NotConverged("the tangent is not finite (a singular augmented Jacobian)")
    return t / np.linalg.norm(t)


def _max_abs(r: np.ndarray) -> float:
    return float(np.max(np.abs(r))) if r.size else 0.0


def correct(
    family: Family,
    z_pred: np.ndarray,
    normal: np.ndarray,
    settings: ContinuationSettings,
    near: Evaluation | None = None,
    derivatives: bool = True,
) -> tuple[np.ndarray, Evaluation, int]:
    """Newton (chord, Broyden-updated) on F = 0 and normal . (z - z_pred) = 0 from z_pred.

    Parameters
    ----------
    family
        The family.
    z_pred
        The predictor in z = (u, p / p_scale), shape (n + 1,).
    normal
        The normal of the hyperplane the corrector stays on, shape (n + 1,).
    settings
        The tolerances (``tol``, ``max_newton``, ``p_scale``).
    near
        The evaluation whose Jacobian starts the chord matrix (the previous point's, when
        given; None: the predictor's).
    derivatives
        Evaluate the result with its derivatives.

    Returns
    -------
    tuple[numpy.ndarray, Evaluation, int]
        z, its evaluation (with derivatives unless told not) and the number of corrector
        steps.

    Raises
    ------
    NotConverged
        If the corrector diverges or does not reach ``tol`` in ``max_newton`` steps.
    BranchEnd
        The family's, where the map cannot be evaluated.
    """
    n, s = family.dim, settings.p_scale
    z = z_pred.copy()
    ev = family.evaluate(z[:n], z[n] * s, derivatives=near is None)
    r = first = _max_abs(ev.residual)
    if r <= settings.tol:
        fresh = near is not None and derivatives
        return z, family.evaluate(z[:n], z[n] * s) if fresh else ev, 0
    A = np.vstack([_augmented(near or ev, s), normal])
    for step in range(1, settings.max_newton + 1):
        rhs = np.append(ev.residual, normal @ (z - z_pred))
        dz = -np.linalg.solve(A, rhs)
        z = z + dz
        if not np.all(np.isfinite(z)):
            raise NotConverged("corrector diverged (a non-finite iterate)")
        r_old = r
        try:
            ev = family.evaluate(z[:n], z[n] * s, derivatives=False)
        except OutsideDomain as exc:  # the iterate, not the branch, left the domain
            raise NotConverged(
                f"corrector diverged (an iterate outside the domain: {exc})"
            ) from None
        r = _max_abs(ev.residual)
        if not np.isfinite(r) or r > 1e3 * max(first, settings.tol):
            raise NotConverged(f"corrector diverged (residual {r:.3g})")
        if r <= settings.tol:
            return z, family.evaluate(z[:n], z[n] * s) if derivatives else ev, step
        if r > 0.1 * r_old:
            ev = family.evaluate(z[:n], z[n] * s)
            A = np.vstack([_augmented(ev, s), normal])
        else:  # Broyden's update: A dz = -rhs before, so the secant condition adds rhs_new
            rhs_new = np.append(ev.residual, normal @ (z - z_pred))
            A = A + np.outer(rhs_new, dz) / (dz @ dz)
    raise NotConverged(f"corrector: residual {r:.3g} after {settings.max_newton} steps")


def start(
    family: Family, u0: np.ndarray, p0: float, direction: float, settings: ContinuationSettings
) -> Point:
    """The fixed point at p = p0 by Newton from u0 (p held), with the tangent whose p-component
    has the sign of ``direction``.

    Parameters
    ----------
    family
        The family.
    u0
        The initial guess of the unknowns, shape (n,).
    p0
        The parameter, held.
    direction
        Its sign is that of the tangent's p-component.
    settings
        The continuation settings.

    Returns
    -------
    Point
        The first point of a branch.

    Raises
    ------
    NotConverged
        If Newton does not converge (:func:`correct`) or the tangent is singular.
    BranchEnd
        The family's, where the map cannot be evaluated.
    """
    n, s = family.dim, settings.p_scale
    e_p = np.zeros(n + 1)
    e_p[n] = 1.0
    z, ev, steps = correct(family, np.append(np.asarray(u0, dtype=float), p0 / s), e_p, settings)
    t = tangent(ev, s, np.sign(direction) * e_p)
    return Point(z[:n], float(z[n] * s), t, ev, steps)


def _step(
    family: Family, prev: Point, ds: float, settings: ContinuationSettings
) -> tuple[np.ndarray, Evaluation, int]:
    s = settings.p_scale
    return correct(family, prev.z(s) + ds * prev.tangent, prev.tangent, settings, prev.ev)


def _point(prev: Point, z: np.ndarray, ev: Evaluation, steps: int, ds: float, s: float) -> Point:
    n = len(prev.u)
    return Point(z[:n], float(z[n] * s), tangent(ev, s, prev.tangent), ev, steps, ds)


def _margin_end(point: Point) -> str | None:
    """Why ``point`` ends the branch by a margin (None while every margin is positive)."""
    name = next((n for n, m in point.ev.margins.items() if not m > 0), None)
    return None if name is None else f"{name} reaches 0 at"


def _no_margin_end(point: Point) -> str | None:
    return None


def _trial(
    family: Family,
    base: Point,
    ds: float,
    end_reason: Callable[[Point], str | None],
    settings: ContinuationSettings,
) -> tuple[Point | None, str | None]:
    """The point at arclength ds from ``base`` (None if it cannot be found) and why it ends the
    branch (None: it does not)."""
    try:
        z, ev, k = _step(family, base, ds, settings)
        point = _point(base, z, ev, k, ds, settings.p_scale)
    except BranchEnd as exc:
        return None, f"{exc.reason} beyond"
    except NotConverged as exc:
        return None, f"the corrector fails ({exc}) beyond"
    return point, end_reason(point)


def bisect_along(
    family: Family,
    prev: Point,
    ds: float,
    end_reason: Callable[[Point], str | None],
    settings: ContinuationSettings,
    bad: tuple[float, str] | None = None,
) -> tuple[list[Point], float, str]:
    """Points after ``prev`` up to the last good one before the first bad one within arclength
    ds along the branch, by bisection until the bracket is p_tol wide in p. A point is bad if
    ``end_reason`` names a reason or if it cannot be found (the map fails: its reason; the
    corrector fails: that). ``bad``: (p, reason) of the point at ds if it was found and is
    bad; else the failure at ds is only a suspicion, and if half the step succeeds it was the
    corrector's (a Newton iterate far off the branch), not the branch's. Every good trial
    point becomes the new base (the predictor then starts from a nearer tangent), so the
    location does not suffer from the tangent line's departure from the branch; a failure at
    the located end is confirmed by one more trial from the last good point.

    Parameters
    ----------
    family
        The family.
    prev
        The last accepted point.
    ds
        The arclength of the step that failed or ended the branch.
    end_reason
        Point -> why it ends the branch (None: it does not).
    settings
        The continuation settings (``p_tol``, ``ds_min``).
    bad
        (p, reason) of the point at ds if it was found and is bad; None: a suspicion.

    Returns
    -------
    tuple[list[Point], float, str]
        The good points, p at the bad end and the reason there (p NaN if the branch does not
        end).
    """
    s = settings.p_scale
    base, hi = prev, ds
    good: list[Point] = []
    p_bad, reason = bad or (float("nan"), "")
    failed = bad is None
    for _ in range(200):
        mid = 0.5 * hi
        point, why = _trial(family, base, mid, end_reason, settings)
        if why is None:
            assert point is not None
            base, hi = point, hi - mid
            good.append(point)
            if np.isnan(p_bad):
                return good, p_bad, reason
        else:
            hi, reason, failed = mid, why, point is None
            p_bad = float((base.z(s) + mid * base.tangent)[-1] * s) if point is None else point.p
        if abs(p_bad - base.p) <= settings.p_tol or hi < 1e-3 * settings.ds_min:
            break
    if failed:
        point, why = _trial(family, base, hi, end_reason, settings)
        if why is None:
            assert point is not None
            return [*good, point], float("nan"), ""
        reason = why
    return good, p_bad, reason


def follow(
    family: Family,
    first: Point,
    p_bounds: tuple[float, float],
    settings: ContinuationSettings,
    period: int = 1,
) -> Branch:
    """Continue from ``first`` (a point with its tangent) until the branch leaves p_bounds, a
    margin or the map ends it, or the step control gives up (see the module docstring).

    Parameters
    ----------
    family
        The family.
    first
        The first point, with its tangent (:func:`start`).
    p_bounds
        The parameter interval (either order).
    settings
        The continuation settings.
    period
        The family's period, recorded in the branch (1: P; 2: P o P).

    Returns
    -------
    Branch
        The accepted points and why the branch ended.

    Raises
    ------
    NotConverged
        If the point at a crossed bound cannot be corrected (:func:`point_at`).
    BranchEnd
        The family's, at a crossed bound.
    """
    s = settings.p_scale
    lo_p, hi_p = bounds = min(p_bounds), max(p_bounds)
    points = [first]

    def ended(why: str) -> Branch:
        return Branch(points, why, period, bounds)

    ds = settings.ds
    failure = ""
    while len(points) < settings.max_points:
        prev = points[-1]
        if settings.dp_max is not None and abs(prev.tangent[-1]) * s * ds > settings.dp_max:
            ds = max(settings.dp_max / (abs(prev.tangent[-1]) * s), settings.ds_min)
        try:
            z, ev, steps = _step(family, prev, ds, settings)
            point = _point(prev, z, ev, steps, ds, s)
        except BranchEnd:
            good, p_bad, reason = bisect_along(family, prev, ds, _no_margin_end, settings)
            for q in good:
                if not lo_p <= q.p <= hi_p:
                    return _to_edge(family, points, q, bounds, settings, period)
                points.append(q)
            if np.isnan(p_bad):  # the corrector's failure: on with shorter steps
                ds = max(0.5 * ds, settings.ds_min)
                continue
            return ended(f"{reason} p = {p_bad:.7g}")
        except NotConverged as exc:
            failure = str(exc)
            ds *= 0.5
            if ds < settings.ds_min:
                return ended(f"step control gave up ({failure})")
            continue
        turn = _turn_factor(point.tangent @ prev.tangent, settings)
        if point.tangent @ prev.tangent < settings.min_cos:
            ds *= min(turn, 0.5)
            if ds < settings.ds_min:
                return ended("step control gave up (tangent turns too fast)")
            continue
        why = _margin_end(point)
        if why is not None:
            good, p_bad, reason = bisect_along(
                family, prev, ds, _margin_end, settings, bad=(point.p, why)
            )
            points += good
            return ended(f"{reason} p = {p_bad:.7g}")
        if not lo_p <= point.p <= hi_p:
            return _to_edge(family, points, point, bounds, settings, period)
        points.append(point)
        newton = 1.5 if steps <= settings.fast_newton else 1.0
        if steps > settings.fast_newton + 2:
            newton = 0.7
        ds = float(np.clip(ds * min(newton, turn), settings.ds_min, settings.ds_max))
    return ended(f"max_points = {settings.max_points} reached")


def _turn_factor(cos: float, settings: ContinuationSettings) -> float:
    """The factor that would make the tangent turn by 0.8 acos(min_cos) over the next step if
    the turn grows in proportion to the step (a smooth branch), within [0.1, 1.5]."""
    turn = float(np.arccos(np.clip(cos, -1.0, 1.0)))
    allowed = 0.8 * float(np.arccos(settings.min_cos))
    return float(np.clip(allowed / max(turn, 1e-12), 0.1, 1.5))


def _to_edge(
    family: Family,
    points: list[Point],
    beyond: Point,
    bounds: tuple[float, float],
    settings: ContinuationSettings,
    period: int,
) -> Branch:
    """The branch up to the bound that ``beyond`` (the point after ``points``) has crossed."""
    edge = bounds[1] if beyond.p > bounds[1] else bounds[0]
    end = point_at(family, points[-1], beyond, edge, settings)
    return Branch([*points, end], f"reached p = {edge:g}", period, bounds)


def point_at(
    family: Family, prev: Point, nxt: Point, p_end: float, settings: ContinuationSettings
) -> Point:
    """The branch point at p = p_end between consecutive points prev and nxt: Newton with p
    held, from the linear interpolation.

    Parameters
    ----------
    family
        The family.
    prev
        The point before p_end.
    nxt
        The point after p_end.
    p_end
        The parameter of the point wanted.
    settings
        The continuation settings.

    Returns
    -------
    Point
        The point at p_end, its tangent oriented along prev's, ``ds`` its distance from prev.

    Raises
    ------
    NotConverged
        If Newton does not converge or the tangent is singular.
    BranchEnd
        The family's, where the map cannot be evaluated.
    """
    s = settings.p_scale
    w = (p_end - prev.p) / (nxt.p - prev.p)
    u0 = prev.u + w * (nxt.u - prev.u)
    e_p = np.zeros(len(u0) + 1)
    e_p[-1] = 1.0
    z, ev, steps = correct(family, np.append(u0, p_end / s), e_p, settings)
    t = tangent(ev, s, prev.tangent)
    return Point(z[:-1], p_end, t, ev, steps, float(np.linalg.norm(z - prev.z(s))))


def branch(
    family: Family,
    u0: np.ndarray,
    p0: float,
    p_end: float,
    settings: ContinuationSettings,
    p_bounds: tuple[float, float] | None = None,
) -> Branch:
    """The branch through the fixed point near u0 at p0, followed towards p_end (and, after a
    fold, wherever it goes within p_bounds, default [p0, p_end]).

    Parameters
    ----------
    family
        The family.
    u0
        The initial guess of the unknowns at p0, shape (n,).
    p0
        The starting parameter.
    p_end
        The parameter the branch is followed towards.
    settings
        The continuation settings.
    p_bounds
        The parameter interval (None: [p0, p_end]).

    Returns
    -------
    Branch
        The branch (:func:`follow`).

    Raises
    ------
    NotConverged
        If the first point cannot be found (:func:`start`).
    BranchEnd
        The family's, at the first point.
    """
    first = start(family, u0, p0, p_end - p0, settings)
    return follow(family, first, p_bounds or (p0, p_end), settings)


# ---------------------------------------------------------------- a family from a formula
MapFunction = Callable[[np.ndarray, float], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class MapFamily:
    """The family of a smooth map given with its derivatives: ``f(u, p) -> (P, P_u, P_p)``;
    ``iterations`` composes it (chain rule). Every multiplier is nontrivial; ``margins(u, p)``
    and ``events(u, p)`` (optional) give the margins and the events.

    Attributes
    ----------
    f
        (u, p) -> (P, P_u, P_p): the map and its derivatives.
    dim
        n, the number of unknowns.
    iterations
        How many times f is composed.
    margins
        (u, p) -> name -> margin (None: no margins).
    events
        (u, p) -> name -> event function (None: no events).
    """

    f: MapFunction
    dim: int
    iterations: int = 1
    margins: Callable[[np.ndarray, float], dict[str, float]] | None = None
    events: Callable[[np.ndarray, float], dict[str, float]] | None = None

    def evaluate(self, u: np.ndarray, p: float, derivatives: bool = True) -> Evaluation:
        """The family at (u, p), every eigenvalue of P_u a multiplier.

        Parameters
        ----------
        u
            The unknowns, shape (n,).
        p
            The parameter.
        derivatives
            Return F_u and F_p (else they are None).

        Returns
        -------
        Evaluation
            F, its Jacobians, the multipliers, margins and events at (u, p).
        """
        x = np.asarray(u, dtype=float)
        P_u = np.eye(self.dim)
        P_p = np.zeros(self.dim)
        for _ in range(self.iterations):
            x, J, dp = self.f(x, p)
            P_u, P_p = J @ P_u, J @ P_p + dp
        mu = np.linalg.eigvals(P_u)
        F_u = P_u - np.eye(self.dim) if derivatives else None
        margins = {} if self.margins is None else self.margins(np.asarray(u), p)
        events = {} if self.events is None else self.events(np.asarray(u), p)
        return Evaluation(x - u, F_u, P_p if derivatives else None, mu, margins, events)

    def doubled(self) -> MapFamily:
        """The family of P o P (its fixed points are P's period-2 points).

        Returns
        -------
        MapFamily
            This family with twice the iterations.
        """
        return replace(self, iterations=2 * self.iterations)
