"""The reward of ``mjhop/Hopper-v0``: bounded terms, tracking first.

``reward = reward_track + reward_survive + reward_ctrl`` (each term in ``info``):

* ``reward_track = track_weight * tolerance(v - v_target)`` in [0, track_weight], the
  ``long_tail`` shape of dm_control's ``rewards.tolerance`` with bounds (0, 0):
  ``1 / ((e / TRACK_MARGIN)^2 + 1)``; it is 0.5 at ``|e| = TRACK_MARGIN`` (0.2 m/s), 0.8 at
  0.1 m/s, 0.2 at 0.4 m/s, so a speed error anywhere in the supported range still has a slope
  (a Gaussian would be flat after a target change across the range). ``v``: the mode's speed
  (:mod:`mjhop.env.modes`).
* ``reward_survive = healthy_reward`` (default 0.1) on a step that does not terminate: small
  beside tracking (about a tenth of it on the gait), and positive, so that ending early never
  pays.
* ``reward_ctrl = -ctrl_cost_weight * mean(a^2)`` in [-ctrl_cost_weight, 0] (default 0.05; the
  action is in the Box(-1, 1) of the torque modes); 0 in ``"speed"`` mode.

On a terminating step ``reward_track = reward_survive = 0``: no reward is computed from a fallen
or blown-up state. Every step's reward therefore lies in
``[-ctrl_cost_weight, track_weight + healthy_reward]`` (:meth:`RewardWeights.bounds`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Speed error (m/s) at which the tracking term is one half.
TRACK_MARGIN = 0.2


def tolerance(error: float, margin: float = TRACK_MARGIN) -> float:
    """dm_control's ``tolerance(error, bounds=(0, 0), margin, sigmoid="long_tail",
    value_at_margin=0.5)``: 1 at zero error, 0.5 at ``margin``, > 0 everywhere.

    Parameters
    ----------
    error
        The speed error (m/s).
    margin
        The error at which the value is 0.5 (m/s).

    Returns
    -------
    float
        ``1 / ((error / margin)^2 + 1)``, in (0, 1].
    """
    x = error / margin
    return 1.0 / (x * x + 1.0)


@dataclass(frozen=True)
class RewardWeights:
    """The weights of the three terms (validated by :class:`mjhop.env.config.EnvConfig`).

    Attributes
    ----------
    track
        ``track_weight``: the tracking term's maximum.
    survive
        ``healthy_reward``: the reward of a step that does not terminate.
    ctrl
        ``ctrl_cost_weight``: the control cost per unit mean squared action.
    """

    track: float
    survive: float
    ctrl: float

    def terms(
        self, v: float, v_target: float, mean_sq_action: float, terminated: bool
    ) -> dict[str, float]:
        """The reward terms of one step.

        Parameters
        ----------
        v
            The mode's speed measure (m/s); NaN: no speed measure yet, no tracking reward.
        v_target
            The target speed (m/s).
        mean_sq_action
            The mean of the squared action entries.
        terminated
            Whether the step terminates the episode (then tracking and survival are 0).

        Returns
        -------
        dict[str, float]
            ``reward_track``, ``reward_survive`` and ``reward_ctrl``.
        """
        ctrl = -self.ctrl * mean_sq_action
        if terminated or not math.isfinite(v):
            track = 0.0
        else:
            track = self.track * tolerance(v - v_target)
        return {
            "reward_track": track,
            "reward_survive": 0.0 if terminated else self.survive,
            "reward_ctrl": ctrl,
        }

    def bounds(self) -> tuple[float, float]:
        """The documented bound of every step's reward.

        Returns
        -------
        tuple[float, float]
            ``(-ctrl, track + survive)``.
        """
        return (-self.ctrl, self.track + self.survive)
