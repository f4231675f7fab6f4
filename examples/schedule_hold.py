"""Hold a speed beyond one gain set's reach with the gain schedule, in MuJoCo.

From the standing drop, the simulator follows the schedule (``Simulator.schedule``: the gains
are G(v_d) at every stride boundary of the speed ramp from rest) and runs ``--strides``
strides at each ``--speeds`` target, printing how the run ended and the last stride's speed.

    python examples/schedule_hold.py [--gains assets/gains_schedule.json] [--speeds 1.3,1.5]
"""

from __future__ import annotations

import argparse

from mjhop.gait import begin_run
from mjhop.params import asset
from mjhop.schedule import GainSchedule, load_gains_file
from mjhop.sim import Simulator
from mjhop.speeds import parse_speeds


def hold(schedule: GainSchedule, v_d: float, strides: int) -> str:
    """One run's line: the speed, the fall (if any) and the last stride's speed."""
    sim = Simulator()
    sim.schedule = schedule
    begin_run(sim, "drop", v_d)
    result = sim.run(strides)
    last = result.strides[-1].speed if result.strides else float("nan")
    end = f"fell: {result.fall.reason}" if result.fall else f"no fall in {strides} strides"
    return f"v_d = {v_d:+.3f} m/s: {end}; the last stride's speed {last:+.4f} m/s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default=str(asset("gains_schedule.json")), help="a schedule file")
    ap.add_argument("--speeds", default="1.3,1.5", help="targets, m/s (LOW:HIGH:N or a list)")
    ap.add_argument("--strides", type=int, default=120)
    args = ap.parse_args()
    schedule = load_gains_file(args.gains)
    if not isinstance(schedule, GainSchedule):
        ap.error(f"--gains {args.gains}: one gain set, not a schedule")
    for v_d in parse_speeds(args.speeds):
        print(hold(schedule, v_d, args.strides))


if __name__ == "__main__":
    main()
