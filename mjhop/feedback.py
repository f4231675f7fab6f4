"""Stride-to-stride feedback: an extension of the paper's controller (issue 24).

The paper's controller changes one parameter per stride, K_v by eq. (22). The stride feedback
changes a set of controller parameters u = (K_v, E0, P_r, D_r, P, ...) at every lift-off, in
proportion to how far the lift-off state lies from the periodic orbit at the current target
speed v_d:

    u_k = u_paper + du_k,    du_k = sat(-K(v_d) (x_hat_k - x_hat*(v_d))),

where x_hat_k = [q, qdot, K_v] is the lift-off state with K_v already jumped by eq. (22),
x_hat*(v_d) the orbit's lift-off state (the fixed point of the open-loop map, on which
du = 0), and K(v_d) a gain matrix (one row per input, 13 columns). For K_v the correction adds
to the update of eq. (22): K_v <- K_v - P_sigma sigma + du_Kv. For a gain it adds to the
gain's value for the coming stride (flight, eqs. 11-14, then stance, eqs. 15-17), on top of
the gains in use (the paper's, or a schedule's G(v_d)). With K = 0 the controller is the
paper's, bit for bit.

x_A is cyclic (translation symmetry): the law ignores it (its deviation is taken as 0, so
K's x_A column has no effect and the translation multiplier stays 1).

Saturation: each du_i is clipped to [-du_max_i, +du_max_i] (the file's box), so that a large
deviation cannot command an absurd gain; a gain whose corrected value would not keep its sign
is kept away from zero by that box (``du_max_i < |u_i|`` is checked for every gain against the
nominal the file records, ``u_star``). The motors' torques stay within the MJCF's ctrlrange
whatever the gains: MuJoCo clamps them (see :attr:`mjhop.sim.Simulator.torque_limits`).

K, x_hat* and u* live at nodes v_0 < ... < v_n (m/s) and are interpolated linearly in v_d in
between; a v_d outside the nodes is an error (as :class:`mjhop.schedule.GainSchedule`).

Large speed changes: the law may carry planned transitions (:mod:`mjhop.transition`): after
a step of v_d (or from the standing drop) that one of them covers, its planned corrections
replace the law for its N lift-offs (:meth:`StrideFeedback.planned_correction`).

File form (:func:`load_feedback`), ``kind`` ``"mjhop.feedback"``, ``version`` 2 (version 1,
the same without ``transitions``, is still read)::

    {"kind": "mjhop.feedback", "version": 2,
     "inputs": ["K_v", "E0", ...],           # u: K_v and gain names of mjhop.params.Gains
     "du_max": [...],                         # the saturation box, one per input (SI units)
     "nodes": {"v_d": [...],                  # strictly increasing, at least two
               "K": [[[...13...], ...], ...], # per node: len(inputs) rows of 13
               "x_hat": [[...13...], ...],    # per node: x_hat* (13)
               "u_star": [[...], ...]},       # per node: the nominal u the design linearised at
     "transitions": [{"source": v_from or "drop", "v_to": ..., "du": [[...], ...],
                      "x_hat": [[...13...], ...]}, ...],   # N rows each
     "note": {...}}                           # optional provenance
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from mjhop.files import write_text
from mjhop.messages import plain
from mjhop.params import GAIN_NAMES, N_HAT, Gains, SettingError
from mjhop.schedule import segment
from mjhop.transition import DROP, Transition, TransitionError, transition_from_doc

FEEDBACK_KIND = "mjhop.feedback"
FEEDBACK_VERSION = 2
#: The versions read: 1 (the law alone) and 2 (the law and its planned transitions).
FEEDBACK_VERSIONS = (1, 2)
FEEDBACK_FILE_KEYS = ("kind", "version", "inputs", "du_max", "nodes", "transitions", "note")
#: The inputs the law may correct: K_v (eq. 22) and the gains of eqs. (11)-(17). P_sigma is
#: not one: it multiplies sigma, which is not known at the lift-off it would act on.
INPUT_NAMES = ("K_v", *(n for n in GAIN_NAMES if n != "P_sigma"))
#: Index of x_A and K_v in x_hat (as mjhop.analysis.maps.poincare).
X_A, K_V = 0, N_HAT - 1


class FeedbackError(SettingError):
    """A feedback file or table that is not valid (the message is one line)."""


@dataclass(frozen=True)
class StrideFeedback:
    """The stride feedback law (see the module docstring).

    Parameters
    ----------
    inputs
        The names of u: ``"K_v"`` and/or gain names (:data:`INPUT_NAMES`), each at most once.
    nodes
        The speeds v_d (m/s) of the nodes, strictly increasing, at least two.
    K
        The gains, shape (len(nodes), len(inputs), 13), in SI units per x_hat coordinate.
    x_star
        The orbits' lift-off states x_hat*, shape (len(nodes), 13).
    u_star
        The nominal u at each node (the gains the design linearised at), shape
        (len(nodes), len(inputs)); provenance and the check of ``du_max``.
    du_max
        The saturation box, one positive bound per input (m for K_v, the gain's unit else).
    transitions
        The planned speed transitions (:mod:`mjhop.transition`), at most one per (source,
        v_to); none by default.

    Raises
    ------
    FeedbackError
        A wrong shape, a non-finite number, an unknown input, nodes not increasing, a box
        that is not positive or would let a gain reach zero, a transition whose speeds lie
        outside the nodes, whose du does not have one column per input, or given twice.
    """

    inputs: tuple[str, ...]
    nodes: tuple[float, ...]
    K: np.ndarray
    x_star: np.ndarray
    u_star: np.ndarray
    du_max: np.ndarray
    transitions: tuple[Transition, ...] = ()

    def __post_init__(self) -> None:
        n, m = len(self.nodes), len(self.inputs)
        unknown = [u for u in self.inputs if u not in INPUT_NAMES]
        if unknown or m == 0 or len(set(self.inputs)) != m:
            raise FeedbackError(
                f"inputs {list(self.inputs)}: need distinct names from {list(INPUT_NAMES)}"
            )
        if n < 2:
            raise FeedbackError(f"a feedback needs at least two nodes, got {plain(self.nodes)}")
        if not all(math.isfinite(v) for v in self.nodes) or any(
            not a < b for a, b in zip(self.nodes, self.nodes[1:])
        ):
            raise FeedbackError(
                f"nodes v_d must be finite and strictly increasing: {plain(self.nodes)}"
            )
        for name, shape in (
            ("K", (n, m, N_HAT)),
            ("x_hat", (n, N_HAT)),
            ("u_star", (n, m)),
            ("du_max", (m,)),
        ):
            value = getattr(self, "x_star" if name == "x_hat" else name)
            if not isinstance(value, np.ndarray) or value.shape != shape:
                got = getattr(value, "shape", None)
                raise FeedbackError(f"{name} must have shape {shape}, got {plain(got)}")
            if not np.all(np.isfinite(value)):
                raise FeedbackError(f"{name} holds a non-finite number (NaN or inf)")
        if not np.all(self.du_max > 0):
            raise FeedbackError(f"du_max must be positive: {plain(self.du_max)}")
        for i, name in enumerate(self.inputs):
            if name != "K_v" and np.any(self.du_max[i] >= np.abs(self.u_star[:, i])):
                raise FeedbackError(
                    f"du_max of {name} ({self.du_max[i]:g}) must be below |{name}| at every "
                    f"node (min {np.abs(self.u_star[:, i]).min():g}) to keep its sign"
                )
        self._check_transitions()

    def _check_transitions(self) -> None:
        keys = [tr.key() for tr in self.transitions]
        if len(set(keys)) != len(keys):
            raise FeedbackError(f"transitions: a (source, v_to) given twice in {keys}")
        for tr in self.transitions:
            if tr.du.shape[1] != len(self.inputs):
                raise FeedbackError(
                    f"transition {tr.key()}: du has {tr.du.shape[1]} columns, "
                    f"the feedback {len(self.inputs)} inputs"
                )
            for v in (tr.v_to,) if tr.source == DROP else (tr.source, tr.v_to):
                self.check(float(v))

    def transition(self, source: float | str, v_to: float) -> Transition | None:
        """The planned transition from ``source`` (a v_from in m/s, or ``"drop"``) to v_to.

        Parameters
        ----------
        source
            The speed the step starts from (m/s), or ``"drop"``.
        v_to
            The target speed (m/s).

        Returns
        -------
        Transition or None
            The transition, or None if the feedback has none for these speeds (the speeds
            must match a transition's exactly).
        """
        for tr in self.transitions:
            if tr.v_to == v_to and (tr.source == source if source == DROP else
                                    tr.source != DROP and tr.source == source):  # fmt: skip
                return tr
        return None

    def planned_correction(
        self, tr: Transition, k: int, x_hat: np.ndarray, v_d: float
    ) -> tuple[np.ndarray, bool]:
        """du_k = du_plan_k + sat(-K(v_d) (x_hat_k - x_hat_plan_k)) at the k-th lift-off of a
        transition (:mod:`mjhop.transition`), and whether the box clipped the tracking term.

        Parameters
        ----------
        tr
            The transition (one of :attr:`transitions`).
        k
            The lift-off's index in the plan, 0 .. tr.strides - 1.
        x_hat
            The lift-off state with K_v after eq. (22).
        v_d
            The target speed (m/s).

        Returns
        -------
        tuple
            du (one per input) and True if the tracking term was saturated.

        Raises
        ------
        FeedbackError
            v_d outside the nodes.
        """
        K, _ = self.at(v_d)
        dx = np.asarray(x_hat, dtype=float) - tr.x_hat[k]
        dx[X_A] = 0.0
        raw = -(K @ dx)
        track = np.clip(raw, -self.du_max, self.du_max)
        return tr.du[k] + track, bool(np.any(track != raw))

    @property
    def span(self) -> tuple[float, float]:
        """The speeds (v_0, v_n) the feedback is defined on."""
        return self.nodes[0], self.nodes[-1]

    def check(self, v_d: float) -> None:
        """Raise FeedbackError if v_d lies outside the nodes.

        Parameters
        ----------
        v_d
            The target speed (m/s).

        Raises
        ------
        FeedbackError
            v_d is not finite or lies outside the nodes.
        """
        lo, hi = self.span
        if not (math.isfinite(v_d) and lo <= v_d <= hi):
            raise FeedbackError(
                f"v_d={plain(v_d)} lies outside the feedback's nodes {lo:+g} .. {hi:+g} m/s"
            )

    def at(self, v_d: float) -> tuple[np.ndarray, np.ndarray]:
        """K(v_d) and x_hat*(v_d), interpolated linearly between the nodes.

        Parameters
        ----------
        v_d
            The target speed (m/s).

        Returns
        -------
        tuple of numpy.ndarray
            K (len(inputs) x 13) and x_hat* (13).

        Raises
        ------
        FeedbackError
            v_d outside the nodes.
        """
        self.check(v_d)
        k, t, node = segment(self.nodes, v_d)
        if node is not None:
            return self.K[node], self.x_star[node]
        return (
            self.K[k] + t * (self.K[k + 1] - self.K[k]),
            self.x_star[k] + t * (self.x_star[k + 1] - self.x_star[k]),
        )

    def raw(self, x_hat: np.ndarray, v_d: float) -> np.ndarray:
        """The unsaturated correction -K(v_d) (x_hat - x_hat*(v_d)), x_A's deviation taken
        as 0 (it is cyclic).

        Parameters
        ----------
        x_hat
            The lift-off state [q, qdot, K_v], shape (13,).
        v_d
            The target speed (m/s).

        Returns
        -------
        numpy.ndarray
            The correction, one per input (before the box).

        Raises
        ------
        FeedbackError
            v_d outside the nodes.
        """
        K, x_star = self.at(v_d)
        dx = np.asarray(x_hat, dtype=float) - x_star
        dx[X_A] = 0.0
        return -(K @ dx)

    def correction(self, x_hat: np.ndarray, v_d: float) -> tuple[np.ndarray, bool]:
        """du_k = sat(-K(v_d) (x_hat_k - x_hat*(v_d))) and whether the box clipped it.

        Parameters
        ----------
        x_hat
            The lift-off state [q, qdot, K_v] with K_v after eq. (22).
        v_d
            The target speed of the coming stride (m/s).

        Returns
        -------
        tuple
            du (one per input) and True if any component was saturated.

        Raises
        ------
        FeedbackError
            v_d outside the nodes.
        """
        du = self.raw(x_hat, v_d)
        clipped = np.clip(du, -self.du_max, self.du_max)
        return clipped, bool(np.any(clipped != du))

    def split(self, du: np.ndarray) -> tuple[float, dict[str, float]]:
        """du as (its K_v part, {gain name: its part}).

        Parameters
        ----------
        du
            A correction, one per input.

        Returns
        -------
        tuple
            The K_v part (0.0 if K_v is not an input) and a dict gain name -> its part.
        """
        dK_v = 0.0
        gains: dict[str, float] = {}
        for name, value in zip(self.inputs, du):
            if name == "K_v":
                dK_v = float(value)
            else:
                gains[name] = float(value)
        return dK_v, gains

    def corrected_gains(self, gains: Gains, du: np.ndarray) -> Gains:
        """The gains for the coming stride: each input gain plus its part of du.

        Parameters
        ----------
        gains
            The gains in use (the paper's or a schedule's).
        du
            The correction, one per input.

        Returns
        -------
        Gains
            ``gains`` with each input gain's part of du added (``gains`` itself if no gain is
            an input).
        """
        _, parts = self.split(du)
        if not parts:
            return gains
        return replace(gains, **{n: getattr(gains, n) + v for n, v in parts.items()})

    def as_doc(self, note: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The file form (see the module docstring).

        Parameters
        ----------
        note
            Optional provenance, stored under ``"note"``.

        Returns
        -------
        dict
            The JSON document.
        """
        doc: dict[str, Any] = {
            "kind": FEEDBACK_KIND,
            "version": FEEDBACK_VERSION,
            "inputs": list(self.inputs),
            "du_max": self.du_max.tolist(),
            "nodes": {
                "v_d": [float(v) for v in self.nodes],
                "K": self.K.tolist(),
                "x_hat": self.x_star.tolist(),
                "u_star": self.u_star.tolist(),
            },
            "transitions": [tr.as_doc() for tr in self.transitions],
        }
        if note is not None:
            doc["note"] = dict(note)
        return doc

    def write(self, path: str | Path, note: Mapping[str, Any] | None = None) -> None:
        """Write the feedback file atomically (:func:`mjhop.files.write_text`).

        Parameters
        ----------
        path
            The file to write.
        note
            Optional provenance, stored under ``"note"``.
        """
        write_text(path, json.dumps(self.as_doc(note), indent=1) + "\n")

    @classmethod
    def zero(
        cls, inputs: Sequence[str], nodes: Sequence[float], x_star: np.ndarray, gains: Gains,
        du_max: Sequence[float] | None = None,
    ) -> StrideFeedback:  # fmt: skip
        """A feedback that does nothing (K = 0) with these nodes and orbits, u* = ``gains``.

        Parameters
        ----------
        inputs
            The names of u (:data:`INPUT_NAMES`).
        nodes
            The speeds v_d of the nodes (m/s), strictly increasing.
        x_star
            The orbits' lift-off states x_hat*, reshaped to (len(nodes), 13).
        gains
            The nominal gains; u* is 0 for K_v and the gain's value else, at every node.
        du_max
            The saturation box, one per input; by default half of abs(u*), or 0.01 where u*
            is 0.

        Returns
        -------
        StrideFeedback
            The law with K = 0.

        Raises
        ------
        FeedbackError
            As the constructor: unknown inputs, bad nodes or shapes, or a box that is not
            below abs(u*) of a gain.
        """
        n, m = len(nodes), len(inputs)
        u = [0.0 if i == "K_v" else getattr(gains, i) for i in inputs]
        box = du_max if du_max is not None else [abs(x) / 2 if x else 0.01 for x in u]
        return cls(
            tuple(inputs),
            tuple(float(v) for v in nodes),
            np.zeros((n, m, N_HAT)),
            np.asarray(x_star, dtype=float).reshape(n, N_HAT),
            np.tile(np.asarray(u, dtype=float), (n, 1)),
            np.asarray(box, dtype=float),
        )


def _array(value: Any, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise FeedbackError(f"{name} must have a rectangular shape, of numbers") from None
    return arr


def feedback_from_doc(doc: Any) -> StrideFeedback:
    """The :class:`StrideFeedback` of a parsed feedback file (see the module docstring).

    Parameters
    ----------
    doc
        The parsed JSON document.

    Returns
    -------
    StrideFeedback
        The law.

    Raises
    ------
    FeedbackError
        A wrong kind or version, an unknown or missing key, a wrong shape, a non-finite number.
    """
    if not isinstance(doc, dict):
        raise FeedbackError("must be a JSON object")
    extra = sorted(set(doc) - set(FEEDBACK_FILE_KEYS))
    version = doc.get("version")
    optional = ("note",) if version == 2 else ("note", "transitions")
    if version == 1 and "transitions" in doc:
        extra = sorted(set(extra) | {"transitions"})
    missing = [k for k in FEEDBACK_FILE_KEYS if k not in optional and k not in doc]
    if extra or missing:
        raise FeedbackError(f"unknown key(s) {extra}, missing key(s) {missing}")
    if (
        doc["kind"] != FEEDBACK_KIND
        or isinstance(version, bool)
        or version not in FEEDBACK_VERSIONS
    ):
        raise FeedbackError(
            f"kind/version {doc['kind']!r}/{version!r}: "
            f"expected {FEEDBACK_KIND!r}/{' or '.join(map(str, FEEDBACK_VERSIONS))}"
        )
    inputs = doc["inputs"]
    if not isinstance(inputs, list) or not all(isinstance(i, str) for i in inputs):
        raise FeedbackError(f"'inputs' must be a list of names from {list(INPUT_NAMES)}")
    table = doc["nodes"]
    if not isinstance(table, dict) or sorted(table) != ["K", "u_star", "v_d", "x_hat"]:
        raise FeedbackError("'nodes' must be an object {'v_d', 'K', 'x_hat', 'u_star'}")
    nodes = table["v_d"]
    if not isinstance(nodes, list) or any(
        isinstance(v, bool) or not isinstance(v, (int, float)) for v in nodes
    ):
        raise FeedbackError(f"'nodes': 'v_d' must be a list of numbers (m/s), got {nodes!r}")
    transitions = doc.get("transitions", [])
    if not isinstance(transitions, list):
        raise FeedbackError("'transitions' must be a list of transitions")
    try:
        planned = tuple(transition_from_doc(t, len(inputs)) for t in transitions)
    except TransitionError as exc:
        raise FeedbackError(str(exc)) from None
    return StrideFeedback(
        tuple(inputs),
        tuple(float(v) for v in nodes),
        _array(table["K"], "K"),
        _array(table["x_hat"], "x_hat"),
        _array(table["u_star"], "u_star"),
        _array(doc["du_max"], "du_max"),
        planned,
    )


def load_feedback(path: str | Path) -> StrideFeedback:
    """The stride feedback of a feedback file.

    Parameters
    ----------
    path
        The JSON file (see the module docstring).

    Returns
    -------
    StrideFeedback
        The law.

    Raises
    ------
    FeedbackError
        One line naming the file: it cannot be read, is not JSON, or is not a valid file.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise FeedbackError(f"cannot read feedback file {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise FeedbackError(f"feedback file {path} is not JSON: {exc}") from None
    try:
        return feedback_from_doc(doc)
    except FeedbackError as exc:
        raise FeedbackError(f"feedback file {path}: {exc}") from None
