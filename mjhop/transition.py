"""Planned speed transitions of the stride feedback (issue 24, large speed changes).

The stride feedback (:mod:`mjhop.feedback`) is linear about the orbit x_hat*(v_d); a step of
v_d by 0.5 m/s puts the hopper far outside where that holds (the box clips, the friction cone
is reached, the speed overshoots). A transition replaces the linear law for the first N
lift-offs after the step by a plan through the nonlinear strides:

    du_k = du_plan_k + sat(-K(v_d) (x_hat_k - x_hat_plan_k)),    k = 0 .. N-1,

where du_plan_k (one per input of the feedback) was found offline by shooting on MuJoCo's own
strides (:mod:`mjhop.analysis.design.transition`) so that the lift-off after the N-th stride is
the target orbit x_hat*(v_to), and x_hat_plan_k are the lift-off states (as the feedback sees
them: K_v after eq. 22, before the correction) the plan passes through. The second term tracks
the plan with the feedback's own gain at v_d and box: from the plan's start it is zero (bit for
bit), and a start off the orbit is corrected about the planned path. From lift-off N on, the
ordinary law du = sat(-K(v_d) (x_hat - x_hat*(v_d))) holds again.

A transition is keyed by where it starts: ``source`` a speed v_from (a step of v_d from v_from
to v_to at a lift-off, from the orbit at v_from) or ``"drop"`` (the standing drop: the plan
starts at the first lift-off, v_d set to v_to at once instead of the ramp of ``mjhop run``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjhop.messages import plain
from mjhop.params import N_HAT, SettingError

#: The source of a transition from the standing drop.
DROP = "drop"
#: The lift-off of the drop's run at which its transition starts (the first; the drop itself
#: starts in flight, not at a lift-off).
DROP_FIRST_LIFTOFF = 1
TRANSITION_KEYS = ("source", "v_to", "du", "x_hat", "note")


class TransitionError(SettingError):
    """A transition that is not valid (the message is one line)."""


@dataclass(frozen=True)
class Transition:
    """A planned transition (see the module docstring).

    Parameters
    ----------
    source
        The speed v_from (m/s) of the step it starts from, or :data:`DROP`.
    v_to
        The target speed (m/s).
    du
        The planned corrections du_plan_k, shape (N, number of the feedback's inputs).
    x_hat
        The planned lift-off states x_hat_plan_k, shape (N, 13).

    Raises
    ------
    TransitionError
        A wrong shape, a non-finite number, a source that is neither a speed nor ``"drop"``.
    """

    source: float | str
    v_to: float
    du: np.ndarray
    x_hat: np.ndarray

    def __post_init__(self) -> None:
        src = self.source
        if isinstance(src, bool) or not (
            src == DROP or (isinstance(src, (int, float)) and math.isfinite(src))
        ):
            raise TransitionError(f"source {src!r}: need a finite v_from (m/s) or {DROP!r}")
        if isinstance(self.v_to, bool) or not (
            isinstance(self.v_to, (int, float)) and math.isfinite(self.v_to)
        ):
            raise TransitionError(f"v_to {self.v_to!r}: need a finite speed (m/s)")
        for name in ("du", "x_hat"):
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.ndim != 2 or len(value) == 0:
                got = getattr(value, "shape", None)
                raise TransitionError(
                    f"{name} must be a non-empty table (N x ...), got {plain(got)}"
                )
            if not np.all(np.isfinite(value)):
                raise TransitionError(f"{name} holds a non-finite number (NaN or inf)")
        if self.x_hat.shape != (len(self.du), N_HAT):
            raise TransitionError(
                f"x_hat must have shape {(len(self.du), N_HAT)} (one state per du), "
                f"got {self.x_hat.shape}"
            )

    @property
    def strides(self) -> int:
        """N, the lift-offs the plan covers."""
        return len(self.du)

    def key(self) -> tuple[float | str, float]:
        """The transition's key in a feedback.

        Returns
        -------
        tuple
            (source, v_to).
        """
        return (self.source, float(self.v_to))

    def as_doc(self) -> dict[str, Any]:
        """The file form: ``source``, ``v_to``, ``du`` and ``x_hat`` (lists).

        Returns
        -------
        dict
            The JSON object.
        """
        src = self.source if self.source == DROP else float(self.source)
        return {"source": src, "v_to": float(self.v_to), "du": self.du.tolist(),
                "x_hat": self.x_hat.tolist()}  # fmt: skip


def transition_from_doc(doc: Any, n_inputs: int) -> Transition:
    """The :class:`Transition` of its file form.

    Parameters
    ----------
    doc
        The parsed JSON object.
    n_inputs
        The number of the feedback's inputs (the width of ``du``).

    Returns
    -------
    Transition
        The transition.

    Raises
    ------
    TransitionError
        An unknown or missing key, a wrong shape, a non-finite number.
    """
    if not isinstance(doc, Mapping):
        raise TransitionError("a transition must be a JSON object")
    extra = sorted(set(doc) - set(TRANSITION_KEYS))
    missing = [k for k in TRANSITION_KEYS if k != "note" and k not in doc]
    if extra or missing:
        raise TransitionError(f"transition: unknown key(s) {extra}, missing key(s) {missing}")
    try:
        du = np.array(doc["du"], dtype=float)
        x_hat = np.array(doc["x_hat"], dtype=float)
    except (TypeError, ValueError):
        raise TransitionError(
            "transition: du and x_hat must be rectangular tables of numbers"
        ) from None
    tr = Transition(doc["source"], doc["v_to"], du, x_hat)
    if du.shape[1] != n_inputs:
        raise TransitionError(
            f"transition {tr.key()}: du has {du.shape[1]} columns, the feedback {n_inputs} inputs"
        )
    return tr


__all__ = ["DROP", "DROP_FIRST_LIFTOFF", "Transition", "TransitionError", "transition_from_doc"]
