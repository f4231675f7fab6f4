"""The design of a gain schedule in v_d: a gain set per node, each node's design started from
its neighbour's.

From an anchor node (a speed with its gain set, whose orbit is found by homotopy from the
default-gain orbits, :func:`analysis.design.first_candidate`) the nodes are designed outwards,
one direction at a time. A node v_k is reached from the designed node v_{k-1}: the orbit at
(v_{k-1}, G_{k-1}) is continued in v_d alone to (v_k, G_{k-1}) (:func:`homotopy`), then
:func:`analysis.design.optimise` minimises the worst nontrivial |mu| at v_k with the same
friction penalty, every candidate continued from the nearest evaluated one. Where G_{k-1} has
no orbit at v_k (its branch ends first), the midpoint is designed first and the node is
reached from there (at most :data:`MAX_HALVINGS` times). Nothing is re-settled from the drop.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from analysis import design
from analysis.gait_continuation import homotopy
from analysis.gait_family import Setting
from analysis.orbit import NoOrbitError
from mjhop.params import Gains

#: How often the gap to a node may be halved when the neighbour's gains have no orbit there.
MAX_HALVINGS = 2


@dataclass(frozen=True)
class Node:
    """A designed node: its speed, the candidate at the start of its design (the neighbour's
    gains at this speed) and the designed one."""

    v_d: float
    start: design.Candidate
    best: design.Candidate
    evaluations: int


def moved_to(point: design.SpeedPoint, gains: Gains, v_to: float) -> design.SpeedPoint:
    """The orbit with ``gains`` continued in v_d alone from ``point`` (at ``gains``) to v_to."""
    a, b = Setting(point.v_d, gains.as_dict()), Setting(float(v_to), gains.as_dict())
    x = homotopy("reference", a, point.x_hat, b, 1, f"the node at {point.v_d:+g} m/s")[0]
    return design.speed_point("reference", v_to, gains, x)


def design_at(
    point: design.SpeedPoint, gains: Gains, names: Sequence[str], max_evals: int, restarts: int
) -> tuple[design.Candidate, design.Candidate, int]:
    """The start candidate at ``point`` and the optimiser's best from it, with the count of
    evaluations."""
    start = design.Candidate(gains, (point,))
    designer = design.Designer(design.Space(tuple(names), gains), start)
    best = design.optimise(designer, max_evals, restarts=restarts)
    return start, best, designer.evaluations


def march(
    anchor: design.Candidate,
    nodes: Sequence[float],
    names: Sequence[str],
    max_evals: int,
    restarts: int = 1,
    log: Callable[[str], None] | None = None,
) -> list[Node]:
    """The nodes ``nodes`` (all on one side of the anchor's speed, ordered outwards) designed
    one after another from ``anchor`` (see the module docstring). Stops at the first node that
    cannot be reached and returns the nodes designed so far."""
    done: list[Node] = []
    point, gains = anchor.points[0], anchor.gains
    for v in nodes:
        try:
            point, gains, n = _reach(point, gains, float(v), names, max_evals, restarts, log)
        except NoOrbitError as exc:
            if log is not None:
                log(f"node {v:+g}: not reached: {exc}")
            break
        done.append(n)
        if log is not None:
            log(f"node {v:+g}: J {n.start.objective:.4f} -> {n.best.objective:.4f}, "
                f"friction {point.required_friction:.3f}, {n.evaluations} evaluations, "
                f"gains {gains.as_dict()}")  # fmt: skip
    return done


def _reach(
    point: design.SpeedPoint,
    gains: Gains,
    v: float,
    names: Sequence[str],
    max_evals: int,
    restarts: int,
    log: Callable[[str], None] | None,
    halvings: int = MAX_HALVINGS,
) -> tuple[design.SpeedPoint, Gains, Node]:
    try:
        moved = moved_to(point, gains, v)
    except NoOrbitError:
        if halvings == 0:
            raise
        mid = 0.5 * (point.v_d + v)
        if log is not None:
            log(f"  no orbit at {v:+g} with the neighbour's gains: designing {mid:+g} first")
        point, gains, _ = _reach(point, gains, mid, names, max_evals, restarts, log, halvings - 1)
        return _reach(point, gains, v, names, max_evals, restarts, log, halvings - 1)
    start, best, n = design_at(moved, gains, names, max_evals, restarts)
    return best.points[0], best.gains, Node(v, start, best, n)
