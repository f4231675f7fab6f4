"""Speed-step responses in MuJoCo: how many strides the speed loop (eqs. 18-22) needs to settle.

* From the gait: start on the MuJoCo gait at v_d = 0, step v_d to +0.5 m/s at a lift-off, hold
  :data:`HOLD` strides, step back to 0 and hold again.
* From the standing drop: :func:`mjhop.gait.begin_run` at +0.5 m/s (with the speed ramp from
  rest, as ``mjhop run``), :data:`DROP_STRIDES` strides.

A segment has settled at the first stride from which every stride's mean speed (x_G advance
over T) stays within 1 % of the step's size (:data:`SETTLE_TOL` x |0.5 m/s|) of the target,
to the end of the segment; ``None`` if it never does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from analysis.robustness import mujoco_gait
from mjhop.gait import begin_run
from mjhop.params import Gains
from mjhop.sim import Simulator

#: The step and its return: v_d from V_FROM to V_TO and back (m/s).
V_FROM, V_TO = 0.0, 0.5
#: Strides per segment of the step from the gait, and of the run from the drop.
HOLD, DROP_STRIDES = 60, 100
SETTLE_TOL = 0.01


def settling_stride(speeds: list[float], target: float, size: float) -> int | None:
    """The first stride (0-based) from which every speed is within SETTLE_TOL x |size| of
    target; None if the last one is not."""
    off = np.abs(np.asarray(speeds) - target) > SETTLE_TOL * abs(size)
    if off.size == 0 or off[-1]:
        return None
    outside = np.flatnonzero(off)
    return int(outside[-1]) + 1 if outside.size else 0


def _speeds(sim: Simulator, strides: int) -> list[float]:
    result = sim.run(strides)
    if result.fall is not None:
        raise RuntimeError(f"the step response fell: {result.fall.kind} ({result.fall.reason})")
    return [r.speed for r in result.strides]


def from_gait(gains: Gains) -> dict[str, Any]:
    """The step V_FROM -> V_TO and back, from the gait at V_FROM."""
    sim = Simulator(gains, V_FROM)
    sim.reset(mujoco_gait(gains, V_FROM).x_hat)
    segments = []
    for v_from, v_to in ((V_FROM, V_TO), (V_TO, V_FROM)):
        sim.v_d = v_to
        speeds = _speeds(sim, HOLD)
        step = v_to - v_from
        segments.append(
            {
                "v_from": v_from,
                "v_to": v_to,
                "speeds": speeds,
                "settling_strides": settling_stride(speeds, v_to, step),
            }  # fmt: skip
        )
    return {"segments": segments}


def from_drop(gains: Gains) -> dict[str, Any]:
    """The run from the standing drop to V_TO (with the ramp of ``mjhop run``)."""
    sim = Simulator(gains, V_TO)
    begin_run(sim, "drop", V_TO)
    speeds = _speeds(sim, DROP_STRIDES)
    return {"v_to": V_TO, "speeds": speeds,
            "settling_strides": settling_stride(speeds, V_TO, V_TO - V_FROM)}  # fmt: skip


def step_responses(gains: Gains) -> dict[str, Any]:
    """Both responses for one gain set, with the gains."""
    return {"gains": gains.as_dict(), "gait": from_gait(gains), "drop": from_drop(gains)}
