"""Continuation of the gait: from a known orbit to any setting, and along any parameter.

* :func:`known_orbit`: the nearest orbit that is known without search, the default-gain orbit at
  v_d (clipped to the gait table's range) from ``assets/orbits.json`` if it fits the MJCF, else
  the reference model's from the standing drop, Newton-corrected on the chosen model;
* :func:`orbit_at`: the orbit at any setting by homotopy continuation from that known one
  (every changed parameter moved linearly with theta from 0 to 1, the branch followed with
  arclength steps and fold turning, the end corrected at theta = 1), not by settling from
  the drop;
* :func:`continue_gait`: the branch in one parameter from a start value, its bifurcations and,
  at a flip, the period-2 branch (:func:`mjhop.analysis.continuation.bifurcation.diagram`).

:func:`diagram_report` turns a diagram into the JSON the command line prints.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mjhop.analysis.continuation.bifurcation import Bifurcation, Diagram, diagram
from mjhop.analysis.continuation.engine import (
    Branch,
    BranchEnd,
    ContinuationSettings,
    NotConverged,
    Point,
    branch,
)
from mjhop.analysis.continuation.engine import start as branch_start
from mjhop.analysis.continuation.family import (
    GaitFamily,
    GaitPoint,
    Path,
    Setting,
    build_map,
    parameter_path,
)
from mjhop.analysis.floquet.orbit import NoOrbitError, periodic_orbit
from mjhop.analysis.maps.poincare import CONTACT_COORDS
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.feedback import StrideFeedback
from mjhop.gait import load_gait
from mjhop.params import SettingError
from mjhop.pool import Workers, executor, map_ordered
from mjhop.schedule import GainSchedule

#: ContinuationSettings of the homotopy from the known orbit (theta from 0 to 1).
HOMOTOPY = ContinuationSettings(ds=0.25, ds_max=0.5, ds_min=1e-4, tol=1e-9, p_scale=1.0, dp_max=0.5)


def known_orbit(
    model: str, v_d: float, workers: Workers = 1, feedback: StrideFeedback | None = None
) -> tuple[Setting, np.ndarray]:
    """The default-gain setting nearest v_d with a known orbit, and that orbit's lift-off state
    on ``model`` (see the module docstring); with a stride ``feedback``, the closed loop's
    (Newton from the open loop's orbit, which is the law's x_hat* where the file was designed).

    Parameters
    ----------
    model
        "reference" or "mujoco".
    v_d
        Target speed (m/s), clipped to the gait table's range.
    workers
        Processes for the finite differences of Newton (1: in process).
    feedback
        The stride feedback (None: the paper's controller).

    Returns
    -------
    tuple[Setting, numpy.ndarray]
        The setting (v_d only) and the orbit's lift-off state, shape (13,).

    Raises
    ------
    NoOrbitError
        If Newton on ``model`` finds no orbit (:func:`mjhop.analysis.floquet.orbit.periodic_orbit`).
    """
    table = load_gait()
    if table is not None:
        v_known = float(np.clip(v_d, table.v_d[0], table.v_d[-1]))
        x0 = table.state(v_known)
    else:
        v_known = float(np.clip(v_d, -0.6, 0.6))
        x0 = periodic_orbit(ReferenceMap.load(v_known)).x_hat
    if model == "reference":
        x0 = x0.copy()
        x0[list(CONTACT_COORDS)] = 0.0
    setting = Setting(v_known)
    orbit = periodic_orbit(build_map(model, setting, feedback), x0, workers=workers)
    return setting, orbit.x_hat


def orbit_at(
    model: str, target: Setting, workers: Workers = 1, feedback: StrideFeedback | None = None
) -> tuple[np.ndarray, Point, GaitFamily]:
    """The lift-off state of the orbit at ``target`` by homotopy from :func:`known_orbit`, with
    the last point of the homotopy and its family (theta = 1 there).

    Parameters
    ----------
    model
        "reference" or "mujoco".
    target
        The setting whose orbit is wanted.
    workers
        Processes for finite differences (1: in process).
    feedback
        A stride feedback: the closed loop's orbit (None: the paper's controller).

    Returns
    -------
    tuple[numpy.ndarray, Point, GaitFamily]
        The lift-off state, shape (13,), the homotopy's last point and its family.

    Raises
    ------
    NoOrbitError
        Naming why the homotopy ended elsewhere (or no known orbit was found).
    """
    known, x_known = known_orbit(model, target.v_d, workers, feedback)
    return homotopy(model, known, x_known, target, workers, "default parameters", feedback)


def homotopy(
    model: str,
    start: Setting,
    x_start: np.ndarray,
    target: Setting,
    workers: Workers = 1,
    start_name: str = "the start",
    feedback: StrideFeedback | None = None,
) -> tuple[np.ndarray, Point, GaitFamily]:
    """The orbit at ``target`` continued from the orbit ``x_start`` at ``start`` (every changed
    parameter moved linearly with theta from 0 to 1), as :func:`orbit_at` returns it.

    Parameters
    ----------
    model
        "reference" or "mujoco".
    start
        The setting of the known orbit (theta = 0).
    x_start
        The known orbit's lift-off state, shape (13,).
    target
        The setting whose orbit is wanted (theta = 1).
    workers
        Processes for finite differences (1: in process).
    start_name
        What the start was, for the error message.
    feedback
        A stride feedback: the closed loop's family (None: the paper's controller).

    Returns
    -------
    tuple[numpy.ndarray, Point, GaitFamily]
        The lift-off state at ``target``, shape (13,), the homotopy's last point and its family.

    Raises
    ------
    NoOrbitError
        Naming where the homotopy ended, if not at theta = 1.
    """

    def path(theta: float) -> Setting:
        return start.lerp(target, theta)

    fam = GaitFamily(model, path, x_start, workers=workers, feedback=feedback)
    if target == start:  # nothing to move: the start's orbit is the one at theta = 1
        return x_start, branch_start(fam, x_start[fam.idx], 1.0, 1.0, HOMOTOPY), fam
    try:
        br = branch(fam, x_start[fam.idx], 0.0, 1.0, HOMOTOPY)
    except (BranchEnd, NotConverged) as exc:
        raise NoOrbitError(target.v_d, "no orbit at the setting", str(exc)) from None
    last = br.points[-1]
    if last.p != 1.0:
        turned = any(a.tangent[-1] * b.tangent[-1] < 0 for a, b in itertools.pairwise(br.points))
        fold = f", turned back at a fold at theta ~ {max(q.p for q in br.points):.6g}"
        raise NoOrbitError(
            target.v_d,
            f"the homotopy from the known orbit ({start_name} at v_d = {start.v_d:+g} "
            f"m/s){fold if turned else ''} ended at theta = {last.p:.6g} of 1",
            br.end,
        )
    return fam.embed(last.u), last, fam


@dataclass(frozen=True)
class Request:
    """One continuation: ``model``, parameter ``name`` from ``p_from`` to ``p_to`` at ``base``
    (the other parameters), with these settings.

    Parameters
    ----------
    model
        "reference" or "mujoco".
    name
        The parameter continued, one of :data:`~mjhop.analysis.continuation.family.PARAMETERS`.
    p_from
        Its start value.
    p_to
        The value it is followed towards.
    base
        The other parameters.
    settings
        The continuation settings.
    switch
        Follow period-2 branches.
    stop_at_friction
        End the branch where the required friction reaches the MJCF's (reference model).
    workers
        Processes for finite differences (1: in process).
    schedule
        A gain schedule the gains follow along a continuation in v_d (:func:`scheduled_path`).
    feedback
        A stride feedback: the closed loop's branch (None: the paper's controller).
    """

    model: str
    name: str
    p_from: float
    p_to: float
    base: Setting = field(default_factory=lambda: Setting(0.0))
    settings: ContinuationSettings = field(default_factory=ContinuationSettings)
    switch: bool = True
    stop_at_friction: bool = False
    workers: Workers = 1
    #: a gain schedule the gains follow along a continuation in v_d (:func:`scheduled_path`)
    schedule: GainSchedule | None = None
    #: a stride feedback closing the loop (:mod:`mjhop.feedback`)
    feedback: StrideFeedback | None = None

    def path(self) -> Path:
        """p -> the setting at parameter value p.

        Returns
        -------
        Path
            :func:`~mjhop.analysis.continuation.family.parameter_path`, or
            :func:`scheduled_path` with a schedule.

        Raises
        ------
        SettingError
            If a schedule is given for a parameter other than v_d.
        """
        if self.schedule is None:
            return parameter_path(self.base, self.name)
        if self.name != "v_d":
            raise SettingError(f"a gain schedule follows v_d only; --param is {self.name}")
        return scheduled_path(self.base, self.schedule)


def scheduled_path(base: Setting, schedule: GainSchedule) -> Path:
    """p -> ``base`` at v_d = p with the schedule's gains G(p) under ``base``'s own settings
    (``--set`` wins, as everywhere: a gain set there stays fixed along the path): the schedule
    is part of the map, so the family's F_p is the total derivative dP/dv_d = P_v + P_G dG/dv_d.
    Outside the schedule's nodes the path is not defined (the family's map raises
    OutsideDomain there, which ends a branch).

    Parameters
    ----------
    base
        The setting whose overrides win over the schedule's gains.
    schedule
        The gain schedule G(v_d).

    Returns
    -------
    Path
        The function p -> Setting.
    """
    return lambda p: Setting(float(p), {**schedule.at(p).as_dict(), **base.values})


def default_settings(p_from: float, p_to: float, p_tol: float = 1e-6) -> ContinuationSettings:
    """Arclength steps for a parameter range: p scaled by the range, at most a tenth of it per
    step; Newton to 1e-9 (the reference map is accurate to about 1e-12); bifurcations and ends
    located to ``p_tol``.

    Parameters
    ----------
    p_from
        The start of the parameter range.
    p_to
        Its end.
    p_tol
        The location accuracy (in p) of bifurcations and ends.

    Returns
    -------
    ContinuationSettings
        The settings.

    Raises
    ------
    ValueError
        If ``p_from`` and ``p_to`` are equal.
    """
    span = abs(p_to - p_from)
    if not span > 0:
        raise ValueError(f"--from and --to must differ, got {p_from:g} twice")
    return ContinuationSettings(
        ds=0.05,
        ds_max=0.6,
        ds_min=1e-5,
        p_scale=span,
        dp_max=span / 10,
        tol=1e-9,
        p_tol=p_tol,
        fast_newton=6,
    )


def continue_gait(req: Request) -> Diagram:
    """The branch of a request, its bifurcations and period-2 branches.

    Parameters
    ----------
    req
        The continuation (see :class:`Request`).

    Returns
    -------
    Diagram
        The branches and their bifurcations.

    Raises
    ------
    NoOrbitError
        If there is no orbit at the start (:func:`orbit_at`).
    NotConverged
        If the first point cannot be corrected.
    BranchEnd
        If the map cannot be evaluated at the first point.
    """
    path = req.path()
    x0, _, _ = orbit_at(req.model, path(req.p_from), req.workers, req.feedback)

    def family(along: Path) -> GaitFamily:
        return GaitFamily(
            req.model,
            along,
            x0,
            workers=req.workers,
            stop_at_friction=req.stop_at_friction,
            feedback=req.feedback,
        )

    fam = family(path)
    if req.schedule is None:
        main = branch(fam, x0[fam.idx], req.p_from, req.p_to, req.settings)
    else:
        schedule, base = req.schedule, req.base
        cuts = node_cuts(req.p_from, req.p_to, schedule.nodes)
        pieces = [family(piece_path(base, schedule, a, b)) for a, b in zip(cuts, cuts[1:])]
        main = across_nodes(pieces, x0[fam.idx], cuts, req.settings)
    return diagram(fam, main, req.settings, switch=req.switch)


def piece_path(base: Setting, schedule: GainSchedule, a: float, b: float) -> Path:
    """The path of one piece of a branch along a schedule, from ``a`` to ``b`` (ends or nodes
    of one node interval): p -> ``base`` at v_d = p with the gains on the line through G(a)
    and G(b). On [a, b] that is G (linear there); beyond, it goes on straight, where a step of
    the branch may land before it is cut back to ``b`` (G itself turns at the node).

    Parameters
    ----------
    base
        The setting whose overrides win over the gains (as in :func:`scheduled_path`).
    schedule
        The gain schedule G(v_d).
    a
        The piece's start.
    b
        Its end.

    Returns
    -------
    Path
        p -> Setting.
    """
    g_a, g_b = schedule.at(a).as_dict(), schedule.at(b).as_dict()

    def path(p: float) -> Setting:
        w = (p - a) / (b - a)
        gains = {k: g_a[k] + w * (g_b[k] - g_a[k]) for k in g_a}
        return Setting(float(p), {**gains, **base.values})

    return path


def node_cuts(p_from: float, p_to: float, nodes: Sequence[float]) -> list[float]:
    """``p_from``, the schedule's nodes strictly between, ``p_to``, in the branch's order.

    Parameters
    ----------
    p_from
        The start of the continuation.
    p_to
        Its end.
    nodes
        The gain schedule's nodes (none without a schedule).

    Returns
    -------
    list[float]
        The ends of the branch's pieces.
    """
    lo, hi = sorted((p_from, p_to))
    inner = sorted((v for v in nodes if lo < v < hi), reverse=p_to < p_from)
    return [p_from, *inner, p_to]


def across_nodes(
    pieces: Sequence[GaitFamily], u0: np.ndarray, cuts: Sequence[float],
    settings: ContinuationSettings,
) -> Branch:  # fmt: skip
    """The branch followed piece by piece between ``cuts``: along a gain schedule, G(v_d) is
    linear between nodes and kinked at them, so F_p = P_v + P_G dG/dv_d jumps there and the
    tangent of one piece is not the next's (in one piece the pseudo-arclength step stalls at
    the node). Each piece has its own family (:func:`piece_path`) and starts afresh
    (:func:`~mjhop.analysis.continuation.engine.start`) at the last point of the one before,
    which stays in the branch (the node appears twice, one evaluation from each side). A piece
    that does not reach its far end (a fold turning back, any other end) ends the branch.

    Parameters
    ----------
    pieces
        The family of each piece.
    u0
        The unknowns at ``cuts[0]``.
    cuts
        The pieces' ends (:func:`node_cuts`).
    settings
        The continuation settings.

    Returns
    -------
    Branch
        The pieces' points in order, and the last piece's end.
    """
    points: list[Point] = []
    for fam, a, b in zip(pieces, cuts, cuts[1:]):
        piece = branch(fam, u0 if not points else points[-1].u, a, b, settings)
        points += piece.points
        if piece.end != f"reached p = {b:g}":
            break
    return replace(piece, points=points, bounds=(min(cuts), max(cuts)))


def _mu(m: complex) -> dict[str, float]:
    return {"re": m.real, "im": m.imag, "abs": abs(m)}


def point_report(point: Point, period: int) -> dict[str, Any]:
    """A branch point: p, the state, period, toe apex, friction, all multipliers, verdicts.

    Parameters
    ----------
    point
        A point of a :class:`~mjhop.analysis.continuation.family.GaitFamily` branch, with
        derivatives.
    period
        The branch's period in strides.

    Returns
    -------
    dict[str, Any]
        The point's JSON.
    """
    data: GaitPoint = point.ev.data
    fl = data.floquet
    assert fl is not None
    nontrivial = [m for m in fl.multipliers if m.label in ("controlled", "internal")]
    return {
        "p": point.p,
        "period_strides": period,
        "x_hat": [float(v) for v in data.x_hat],
        "period": data.period,
        "toe_apex": data.toe_apex,
        "required_friction": data.required_friction,
        "multipliers": [m.as_dict() for m in fl.multipliers],
        "max_abs": max(abs(m.mu) for m in nontrivial),
        "max_internal_abs": fl.max_internal_abs,
        "internal_stable": fl.internal_stable,
        "orbit_stable": fl.orbit_stable,
        "newton_steps": point.newton_steps,
    }


def _bifurcation_report(bif: Bifurcation, period: int) -> dict[str, Any]:
    return {**bif.as_dict(), "point": point_report(bif.point, period)}


def branch_report(br: Branch, bifs: list[Bifurcation], parent: int | None) -> dict[str, Any]:
    """A branch: its period, parent flip, end, points and bifurcations.

    Parameters
    ----------
    br
        The branch.
    bifs
        Its bifurcations.
    parent
        The index of the flip it was started at (None: the period-1 branch).

    Returns
    -------
    dict[str, Any]
        The branch's JSON (:func:`point_report` per point).
    """
    return {
        "period_strides": br.period,
        "parent_flip": parent,
        "end": br.end,
        "points": [point_report(pt, br.period) for pt in br.points],
        "bifurcations": [_bifurcation_report(b, br.period) for b in bifs],
    }


def diagram_report(req: Request, d: Diagram, seconds: float) -> dict[str, Any]:
    """The JSON of one continuation: what was asked, every parameter in effect at the start,
    the branches with their points, bifurcations and ends, and the wall time.

    Parameters
    ----------
    req
        The continuation asked for.
    d
        Its diagram.
    seconds
        The wall time (s).

    Returns
    -------
    dict[str, Any]
        The report's JSON.
    """
    scheduled = {} if req.schedule is None else {"schedule": req.schedule.as_doc()["schedule"]}
    return {
        "model": req.model,
        "param": req.name,
        "from": req.p_from,
        "to": req.p_to,
        "parameters": req.path()(req.p_from).as_dict(),
        **scheduled,
        "branches": [
            branch_report(br, bifs, parent)
            for br, bifs, parent in zip(d.branches, d.bifurcations, d.parents, strict=True)
        ],
        "seconds": seconds,
    }


def run_request(req: Request) -> dict[str, Any]:
    """One continuation and its report (the task a worker runs), with its CPU time
    (``cpu_seconds``: on a shared machine the wall time ``seconds`` stretches); without an
    orbit at the start, the report has ``error`` (why) and no branches.

    Parameters
    ----------
    req
        The continuation.

    Returns
    -------
    dict[str, Any]
        :func:`diagram_report`'s JSON with ``cpu_seconds`` and ``error`` (None if none).
    """
    start, cpu = time.perf_counter(), time.process_time()
    error: str | None = None
    try:
        d = continue_gait(req)
    except (NoOrbitError, NotConverged, BranchEnd) as exc:
        d, error = Diagram([], [], []), str(exc)
    report = diagram_report(req, d, time.perf_counter() - start)
    return {**report, "cpu_seconds": time.process_time() - cpu, "error": error}


def run_requests(
    reqs: Sequence[Request],
    workers: Workers = None,
    scheduler: str | None = None,
    progress: Callable[[], None] | None = None,
) -> list[dict[str, Any]]:
    """The reports of ``reqs`` in order: in this process, or on ``workers`` local processes
    or a Dask scheduler (:func:`mjhop.pool.executor`). Each task is a whole deterministic
    continuation whose own finite differences run in its process, so the reports do not
    depend on where they ran (but for ``seconds``). ``progress`` is called once per finished
    request, in order.

    Parameters
    ----------
    reqs
        The continuations.
    workers
        Local processes (None or 1: in this process; see :data:`mjhop.pool.Workers`).
    scheduler
        The address of a Dask scheduler (None: local).
    progress
        Called once per finished request.

    Returns
    -------
    list[dict[str, Any]]
        The reports (:func:`run_request`) in the order of ``reqs``.
    """
    done = progress or (lambda: None)

    def each(results: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
        out = []
        for rep in results:
            out.append(rep)
            done()
        return out

    if scheduler is None and workers in (None, 1):
        return each(run_request(r) for r in reqs)
    if scheduler is None:
        return each(map_ordered(run_request, reqs, workers))
    with executor(None, scheduler) as pool:
        return each(map_ordered(run_request, reqs, pool))
