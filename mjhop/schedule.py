"""Gain scheduling in v_d: the controller's gains as piecewise-linear functions of the target
speed.

A :class:`GainSchedule` holds a gain set G_k (all ten gains of eqs. 11-17 and 22) at each of
its nodes v_0 < v_1 < ... < v_n (m/s). At a target speed v_d in [v_k, v_{k+1}] each gain is
interpolated linearly in v_d, G(v_d) = G_k + (v_d - v_k) / (v_{k+1} - v_k) (G_{k+1} - G_k).
Linear, not in log space: a gain may be 0 (every gain but E0 allows it), and the torques of
eqs. (11)-(17) are linear in each gain, so at a given state the commanded torque is
interpolated linearly too. Outside [v_0, v_n] the schedule is not defined (an error, not an
extrapolation).

At a fixed v_d the scheduled controller is the paper's controller with the gains G(v_d)
(:meth:`GainSchedule.at`). Where v_d moves during a run (a ramp, a step) the gains follow it at
every stride boundary, where v_d changes (:class:`mjhop.sim.Simulator`'s ``schedule``).

The file form is the ``mjhop.gains`` schema's version 2 (:func:`load_gains_file`); version 1
files, one gain set, load unchanged.
"""

from __future__ import annotations

import bisect
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjhop.files import write_text
from mjhop.messages import plain
from mjhop.params import (
    GAIN_NAMES,
    GAIN_UNITS,
    GAINS_KIND,
    GAINS_VERSION,
    Gains,
    SettingError,
    _gains_from_doc,
    read_gains_file,
)

#: The ``"version"`` of a gains file holding a schedule.
SCHEDULE_VERSION = 2
#: The keys a schedule file may have (``note`` optional).
SCHEDULE_FILE_KEYS = ("kind", "version", "units", "schedule", "note")


def segment(nodes: Sequence[float], v_d: float) -> tuple[int, float, int | None]:
    """Where v_d lies among increasing ``nodes`` (it must lie within them): the segment k, the
    weight t of v_d = (1 - t) nodes[k] + t nodes[k + 1], and the node v_d equals exactly, if
    any (so that a value at a node is that node's own, not a sum that rounds).

    Parameters
    ----------
    nodes
        The speeds (m/s), strictly increasing, at least two.
    v_d
        The speed, within ``nodes[0] .. nodes[-1]``.

    Returns
    -------
    tuple of (int, float, int or None)
        ``k``, ``t`` and the index of the node equal to v_d (None between nodes).
    """
    k = min(bisect.bisect_right(nodes, v_d), len(nodes) - 1) - 1
    v0, v1 = nodes[k], nodes[k + 1]
    node = k if v_d == v0 else k + 1 if v_d == v1 else None
    return k, (v_d - v0) / (v1 - v0), node


@dataclass(frozen=True)
class GainSchedule:
    """Gain sets ``gains`` at the speeds ``nodes`` (m/s, strictly increasing, at least two),
    interpolated linearly in v_d between them (see the module docstring).

    Attributes
    ----------
    nodes
        The speeds v_0 < v_1 < ... < v_n (m/s), at least two.
    gains
        The gain set G_k at each node, one per node.

    Raises
    ------
    mjhop.params.SettingError
        Fewer than two nodes, not one gain set per node, a node that is not a finite number,
        nodes not strictly increasing, or a gain set that is not a :class:`~mjhop.params.Gains`.
    """

    nodes: tuple[float, ...]
    gains: tuple[Gains, ...]

    def __post_init__(self) -> None:
        nodes = self.nodes
        if len(nodes) < 2:
            raise SettingError(
                f"a gain schedule needs at least two nodes, got {plain(list(nodes))}"
            )
        if len(self.gains) != len(nodes):
            raise SettingError(
                f"a gain schedule needs one gain set per node: {len(nodes)} nodes, "
                f"{len(self.gains)} gain sets"
            )
        for v in nodes:
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise SettingError(f"schedule node v_d={plain(v)} must be a finite speed in m/s")
        for a, b in zip(nodes, nodes[1:]):
            if not a < b:
                raise SettingError(
                    f"schedule nodes must be strictly increasing: {plain(a)} then {plain(b)} "
                    f"in {plain(list(nodes))}"
                )
        for g in self.gains:
            if not isinstance(g, Gains):
                raise SettingError(f"schedule gain set {g!r} is not a Gains")

    @property
    def span(self) -> tuple[float, float]:
        """The speeds (v_0, v_n) the schedule is defined on."""
        return self.nodes[0], self.nodes[-1]

    def at(self, v_d: float) -> Gains:
        """The gain set G(v_d), interpolated linearly between the nodes.

        Parameters
        ----------
        v_d
            Target speed (m/s).

        Returns
        -------
        Gains
            G(v_d); at a node, that node's gain set itself.

        Raises
        ------
        mjhop.params.SettingError
            Naming ``v_d`` when it lies outside the nodes' span (or is not finite).
        """
        lo, hi = self.span
        if not (math.isfinite(v_d) and lo <= v_d <= hi):
            raise SettingError(
                f"v_d={plain(v_d)} lies outside the gain schedule's nodes {lo:+g} .. {hi:+g} m/s"
            )
        k, t, node = segment(self.nodes, v_d)
        if node is not None:
            return self.gains[node]
        a, b = self.gains[k].as_dict(), self.gains[k + 1].as_dict()
        return Gains(**{n: a[n] + t * (b[n] - a[n]) for n in GAIN_NAMES})

    def as_doc(self, note: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The file form (see :func:`load_gains_file`).

        Parameters
        ----------
        note
            Provenance stored as the file's ``note`` (None: no ``note``).

        Returns
        -------
        dict[str, Any]
            The version-2 ``mjhop.gains`` document.
        """
        doc: dict[str, Any] = {
            "kind": GAINS_KIND,
            "version": SCHEDULE_VERSION,
            "units": dict(GAIN_UNITS),
            "schedule": {
                "v_d": [float(v) for v in self.nodes],
                "gains": [g.as_dict() for g in self.gains],
            },
        }
        if note is not None:
            doc["note"] = dict(note)
        return doc

    def write(self, path: str | Path, note: Mapping[str, Any] | None = None) -> None:
        """Write the schedule file atomically (as :meth:`mjhop.params.Gains.write`).

        Parameters
        ----------
        path
            The JSON file.
        note
            Provenance stored as the file's ``note`` (None: no ``note``).
        """
        write_text(path, json.dumps(self.as_doc(note), indent=2) + "\n")


def load_gains_file(path: str | Path) -> Gains | GainSchedule:
    """A gains file of either form: version 1, one gain set (:func:`mjhop.params.load_gains`),
    or version 2, a schedule: ``{"kind": "mjhop.gains", "version": 2, "units": {NAME: UNIT},
    "schedule": {"v_d": [v_0, ...], "gains": [{NAME: VALUE}, ...]}, "note": {...}}``, one gain
    set per node, each checked as a version-1 file's.

    Parameters
    ----------
    path
        The gains file.

    Returns
    -------
    Gains or GainSchedule
        The gain set (version 1) or the schedule (version 2).

    Raises
    ------
    mjhop.params.GainsFileError
        Naming the file and the bad key or value: it cannot be read, is not JSON, or is not a
        valid gains file of either form.
    """
    return read_gains_file(path, gains_from_doc)


def gains_from_doc(doc: Any) -> Gains | GainSchedule:
    """The gain set or schedule of a parsed gains file (see :func:`load_gains_file`).

    Parameters
    ----------
    doc
        The parsed JSON document.

    Returns
    -------
    Gains or GainSchedule
        The gain set (version 1) or the schedule (version 2).

    Raises
    ------
    mjhop.params.SettingError
        The document is not a valid gains file of either form.
    """
    if isinstance(doc, dict) and doc.get("version") == SCHEDULE_VERSION:
        return _schedule_from_doc(doc)
    return _gains_from_doc(doc)


def _schedule_from_doc(doc: dict[str, Any]) -> GainSchedule:
    extra = sorted(set(doc) - set(SCHEDULE_FILE_KEYS))
    if extra:
        raise SettingError(f"unknown key(s) {extra}; allowed: {list(SCHEDULE_FILE_KEYS)}")
    if doc.get("kind") != GAINS_KIND:
        raise SettingError(f"kind {doc.get('kind')!r}: expected {GAINS_KIND!r}")
    table = doc.get("schedule")
    if not isinstance(table, dict) or sorted(table) != ["gains", "v_d"]:
        raise SettingError("'schedule' must be an object {'v_d': [...], 'gains': [{...}, ...]}")
    nodes, sets = table["v_d"], table["gains"]
    if not isinstance(nodes, list) or not isinstance(sets, list):
        raise SettingError("'schedule': 'v_d' and 'gains' must be lists, one entry per node")
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in nodes):
        raise SettingError(f"'schedule': 'v_d' must be numbers (m/s), got {nodes!r}")
    gains = tuple(_node_gains(doc.get("units"), i, g) for i, g in enumerate(sets))
    return GainSchedule(tuple(float(v) for v in nodes), gains)


def _node_gains(units: Any, index: int, values: Any) -> Gains:
    """Node ``index``'s gain set, checked as a version-1 file with these units and gains."""
    one = {"kind": GAINS_KIND, "version": GAINS_VERSION, "units": units, "gains": values}
    try:
        return _gains_from_doc(one)
    except SettingError as exc:
        raise SettingError(f"schedule node {index}: {exc}") from None
