"""Gymnasium environment ``mjhop/Hopper-v0``: the paper's hopper with its speed target exposed.

The environment wraps :class:`mjhop.sim.Simulator` (same MJCF, controller, event location and
fall detection) and follows Gymnasium's ``Hopper-v5`` in naming and behaviour where it can.
``gymnasium.make("mjhop:mjhop/Hopper-v0", control="residual", task="schedule")``.

The package: :mod:`~mjhop.env.config` (the arguments, validated in :class:`EnvConfig`),
:mod:`~mjhop.env.modes` (the control modes: action, env step, speed measure),
:mod:`~mjhop.env.observation` (layout, box and scales), :mod:`~mjhop.env.rewards`,
:mod:`~mjhop.env.termination`, :mod:`~mjhop.env.tasks`, :mod:`~mjhop.env.rendering` and
:mod:`~mjhop.env.hopper` (the class).

Control modes (``control=``)
----------------------------
* ``"residual"`` (default): the action adds torques to the paper's controller, eqs. (11)-(17),
  with the speed loop (18)-(22) tracking the current target. A zero action is the paper's gait.
* ``"torque"``: the paper's torque law is off; the action is the three joint torques alone.
  (Phases and K_v are still tracked by the simulator and observed.)
* ``"speed"``: stride level. One env step is one stride, lift-off to lift-off; the action is the
  v_d the speed loop (18)-(22) tracks during that stride.

In the torque modes one env step lasts ``control_dt`` (default 0.01 s = 100 MuJoCo steps of
1e-4 s; a multiple of the model's time step). Env steps end on the fixed grid ``k * control_dt``
after the reset; an event-located step can make one env step up to one MuJoCo step shorter or
longer. ``dt`` is ``control_dt`` in the torque modes and ``NOMINAL_STRIDE_PERIOD`` (0.27 s) in
``"speed"`` mode; ``metadata["render_fps"] = 1 / dt``.

Contact (``contact=``)
----------------------
``"soft"`` (default): MuJoCo's soft contact at the MJCF's time step, as above. ``"ideal"``: the
paper's rigid contact, :class:`mjhop.sim.rigid.RigidSimulator` at
:data:`mjhop.sim.rigid.RIGID_DT` (the impact map at touchdown, the tiptoe pinned in stance, lift-off
at lambda_z = 0); a stance outside the MJCF's friction cone ends the episode as the fall
``"slip"``. The observation, reward and termination are the same functions for both.

Action space
------------
Torque modes: ``Box(-1, 1, (3,), float32)``; action ``a`` gives the torques
``tau = a * torque_scale`` (N m) on (th12, th23, th_r), i.e. (M_B, M_C, M_D) of Fig. 1. An
action outside the box raises ``ValueError`` (nothing is clipped; wrap the env in
``gymnasium.wrappers.ClipAction`` if your agent needs that). Default ``torque_scale``: torque
mode (500, 500, 400), the motors' torque limits (the MJCF's ``ctrlrange``), and a larger one is
refused; residual mode (40, 40, 25), about 10 % of them (the law plus the residual saturates at
the limits, as a motor does).

``"speed"`` mode: ``Box(-0.65, 0.65, (1,), float32)`` in m/s, the supported range
``mjhop.params.SUPPORTED_SPEEDS``: the v_d of the next stride (``info["v_d"]``); a plain float
is accepted too. With ``normalize_action=True`` the box is ``Box(-1, 1)``, mapped linearly onto
the supported range (v_d = 0.65 a).

Observation
-----------
See :mod:`mjhop.env.observation` for the 14 entries and the optional per-entry scaling
(``scale_observation=True``).

Tasks (``task=``), reward, episode end
--------------------------------------
``track``, ``schedule``, ``push``, ``terrain``: :mod:`mjhop.env.tasks`. Reward:
:mod:`mjhop.env.rewards` (bounded, tracking first, each term in ``info``). Speed measure of the
tracking term: in ``"speed"`` mode the stride speed (x_G difference over the period, the speed
loop's own measure, eq. 18); in the torque modes x_G's mean velocity over the trailing window of
``round(0.27 s / control_dt)`` env steps (one nominal stride; shorter after a reset), so that
the gait's speed oscillation within a stride averages out. Termination:
:mod:`mjhop.env.termination` (falls of the simulator, physical healthy ranges); ``info`` of a
terminal step has ``termination``, ``termination_detail`` (and ``fall_kind`` for a fall). A
terminal observation outside the box is clipped into it; after a simulator failure it is the one
from before the failing step. Truncation comes from the ``TimeLimit`` of the registration
(1000 env steps by default).

Reset
-----
The target is ``target_speed`` (a float, or a ``(low, high)`` range sampled uniformly at every
reset; default the whole supported range, ``schedule``: :data:`mjhop.env.tasks.SCHEDULE_RANGE`),
or ``options["target_speed"]`` for one episode. The start state is the lift-off state of the
periodic gait at the target, linearly interpolated in v_d from ``orbits_file`` (default
``assets/orbits.json``; targets beyond the grid take the nearest end) when that file matches the
MJCF and the gains (P_sigma excepted: the orbit does not depend on it); otherwise the standing
drop of :func:`mjhop.params.standing_drop`. ``info["reset_from"]`` says which. Reset noise
``U(-s, s)``, ``s = reset_noise_scale``, is added to th1, th12, th23, th_r and all six
velocities; for z_A and zdot_A its absolute value. x_A is then set so that x_G = 0.

Info
----
Every step: ``x_G``, ``xdot_G`` (CoM, m and m/s), ``phase``, ``time`` (s), ``target_speed``,
``v_d`` (what the speed loop tracked), ``x_velocity`` (the speed measure), ``n_strides`` and the
reward terms; ``stride`` (a dict of :class:`mjhop.sim.StrideRecord`) at a step in which a stride
completed (the last one if several).

Rendering
---------
``render_mode`` ``"rgb_array"`` ((height, width, 3) uint8), ``"depth_array"`` ((height, width)
float32, metres) or ``"human"`` (MuJoCo's passive viewer, paced to real time). ``"human"`` needs
a display: on Linux without DISPLAY/WAYLAND_DISPLAY construction fails with a clear error and
``metadata["render_modes"]`` leaves it out (so ``check_env`` with render checks passes).
:meth:`HopperEnv.render_segmentation` gives (height, width, 2) int32 (object id, object type).
Off-screen frames come from :func:`mjhop.pictures.video.make_renderer` (importing
:mod:`mjhop.pictures.video` at
the first frame sets ``MUJOCO_GL=egl`` unless a backend was chosen). ``camera``: ``None``
(default) tracks the hopper's CoM from the side; a name or id selects an MJCF camera (-1: free).

Copies
------
``pickle`` and ``copy.deepcopy`` of the env (unwrapped or wrapped) carry its running state: the
simulator's snapshot, the RNG, the task, the mode's speed window, the last observation and the
episode's end. The copy's next step equals the original's bit for bit (a planner can branch from
it); the two are independent afterwards. A renderer is not copied: the copy makes its own.
"""

from mjhop.env.config import (
    CONTROL_MODES,
    DEFAULT_CONTROL_DT,
    DEFAULT_SIZE,
    NOMINAL_STRIDE_PERIOD,
    RENDER_MODES,
    RESIDUAL_TORQUE_SCALE,
    TASKS,
    ControlMode,
    EnvConfig,
)
from mjhop.env.hopper import SPEED_ACTION_BOUND, HopperEnv
from mjhop.env.observation import X_A_BOUND
from mjhop.env.rendering import DEFAULT_CAMERA_CONFIG, display_available
from mjhop.env.termination import TERMINATIONS, Termination

__all__ = [
    "CONTROL_MODES",
    "DEFAULT_CAMERA_CONFIG",
    "DEFAULT_CONTROL_DT",
    "DEFAULT_SIZE",
    "NOMINAL_STRIDE_PERIOD",
    "RENDER_MODES",
    "RESIDUAL_TORQUE_SCALE",
    "SPEED_ACTION_BOUND",
    "TASKS",
    "TERMINATIONS",
    "X_A_BOUND",
    "ControlMode",
    "EnvConfig",
    "HopperEnv",
    "Termination",
    "display_available",
]
