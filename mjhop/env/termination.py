"""Why an episode of ``mjhop/Hopper-v0`` ends: :class:`Termination` and the healthy ranges.

An episode terminates on

* ``"fall"``: the simulator's own fall criteria (:class:`mjhop.sim.Fall`; ``fall_kind`` is one
  of :data:`mjhop.sim.FALL_KINDS`: below_ground, hip_low, runaway, collapsed, and with
  ``contact="ideal"`` slip);
* ``"unhealthy"``: the state leaves the healthy ranges below (checked after every env step);
* ``"no_liftoff"``: ``"speed"`` mode, no lift-off within :data:`mjhop.sim.MAX_STRIDE_TIME`;
* ``"simulation_error"``: a MuJoCo instability or a non-finite state (a bug: never seen in the
  robustness runs of the README).

Healthy ranges, in the spirit of Hopper-v5's ``healthy_*``: the envelope of the periodic gaits
of the supported range (every MuJoCo step of two strides on each of the 27 orbits of
``assets/orbits.json``) widened by a margin. Heights are above the ground under the hopper
(``Simulator.ground_height`` on the ``terrain`` task, else 0).

=====================  ==============  ===================  ==================================
quantity               gait envelope   healthy range        margin
=====================  ==============  ===================  ==================================
hinge rates th1..th_r  <= 18.9 rad/s   <= 40 rad/s          about 2x (the sim's runaway: 100)
hip D height           >= 0.970 m      >= 0.75 m            0.22 m (the sim's hip_low: 0.4 m)
CoM height z_G         0.906-0.967 m   0.70-1.25 m          0.2 m below, 0.28 m above
thigh attitude         1.477-1.698     1.13-2.05 rad        0.35 rad (20 deg) each side
th1 + th12 + th23
time since lift-off    0.216-0.28 s    <= 0.56 s            2x the longest period
=====================  ==============  ===================  ==================================
"""

from __future__ import annotations

from dataclasses import dataclass

from mjhop.sim import MAX_STRIDE_TIME, Fall

TERMINATIONS: tuple[str, ...] = ("fall", "unhealthy", "no_liftoff", "simulation_error")

#: Largest healthy hinge rate (rad/s) of th1, th12, th23 and th_r.
MAX_JOINT_RATE = 40.0
#: Lowest healthy height (m) of the hip D above the ground.
MIN_HIP_HEIGHT = 0.75
#: Healthy range (m) of the CoM height above the ground.
COM_HEIGHT_RANGE = (0.70, 1.25)
#: Healthy range (rad) of the thigh's attitude th1 + th12 + th23 from the horizontal.
THIGH_ATTITUDE_RANGE = (1.13, 2.05)
#: Longest healthy time (s) since the last lift-off (or the reset).
MAX_STRIDE_GAP = 0.56


@dataclass(frozen=True)
class Termination:
    """Why an episode ended.

    Attributes
    ----------
    kind
        One of :data:`TERMINATIONS`.
    detail
        A one-line description.
    fall_kind
        For a fall, the simulator's fall kind (:data:`mjhop.sim.FALL_KINDS`); else ``None``.

    Raises
    ------
    ValueError
        If ``kind`` is not in :data:`TERMINATIONS`.
    """

    kind: str
    detail: str
    fall_kind: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in TERMINATIONS:
            raise ValueError(f"termination kind {self.kind!r}: one of {', '.join(TERMINATIONS)}")

    @classmethod
    def fall(cls, fall: Fall) -> Termination:
        """The termination of a fall of the simulator.

        Parameters
        ----------
        fall
            The simulator's fall.

        Returns
        -------
        Termination
            Kind ``"fall"``, with the fall's kind, reason and time.
        """
        return cls("fall", f"{fall.kind}: {fall.reason} at t={fall.time:.4f} s", fall.kind)

    @classmethod
    def no_liftoff(cls) -> Termination:
        """The termination of a ``"speed"``-mode step without a lift-off.

        Returns
        -------
        Termination
            Kind ``"no_liftoff"``.
        """
        return cls("no_liftoff", f"no lift-off within {MAX_STRIDE_TIME} s")

    def info(self) -> dict[str, str]:
        """The ``info`` entries of a terminal step.

        Returns
        -------
        dict[str, str]
            ``termination``, ``termination_detail`` and, for a fall, ``fall_kind``.
        """
        out = {"termination": self.kind, "termination_detail": self.detail}
        if self.fall_kind is not None:
            out["fall_kind"] = self.fall_kind
        return out


@dataclass(frozen=True)
class Posture:
    """The quantities the healthy ranges bound, at one state (heights above the ground).

    Attributes
    ----------
    joint_rates
        The hinge rates of th1, th12, th23 and th_r (rad/s).
    hip_height
        The height of the hip D (m).
    com_height
        The CoM height z_G (m).
    thigh_attitude
        The thigh's attitude th1 + th12 + th23 from the horizontal (rad).
    stride_gap
        The time since the last lift-off, or the reset (s).
    """

    joint_rates: tuple[float, float, float, float]
    hip_height: float
    com_height: float
    thigh_attitude: float
    stride_gap: float


def unhealthy(p: Posture) -> Termination | None:
    """``"unhealthy"`` naming the first range the posture leaves, else None.

    Parameters
    ----------
    p
        The posture of the current state.

    Returns
    -------
    Termination | None
        An ``"unhealthy"`` termination, or ``None`` if every quantity is in its healthy range.
    """
    rate = max(abs(r) for r in p.joint_rates)
    if rate > MAX_JOINT_RATE:
        return _out(f"hinge rate {rate:.1f} rad/s above {MAX_JOINT_RATE}")
    if p.hip_height < MIN_HIP_HEIGHT:
        return _out(f"hip height {p.hip_height:.3f} m below {MIN_HIP_HEIGHT}")
    lo, hi = COM_HEIGHT_RANGE
    if not lo <= p.com_height <= hi:
        return _out(f"CoM height {p.com_height:.3f} m outside [{lo}, {hi}]")
    lo, hi = THIGH_ATTITUDE_RANGE
    if not lo <= p.thigh_attitude <= hi:
        return _out(f"thigh attitude {p.thigh_attitude:.3f} rad outside [{lo}, {hi}]")
    if p.stride_gap > MAX_STRIDE_GAP:
        return _out(f"{p.stride_gap:.3f} s since the last lift-off (at most {MAX_STRIDE_GAP})")
    return None


def _out(detail: str) -> Termination:
    return Termination("unhealthy", detail)
