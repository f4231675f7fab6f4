"""The environment's configuration, validated in one place: :class:`EnvConfig`.

Every argument of :class:`mjhop.env.HopperEnv` lands here; a bad value raises ``ValueError``
naming the value and what is allowed, before anything is built.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mjhop.env.observation import OBSERVATION_EXTRAS
from mjhop.env.tasks import SCHEDULE_RANGE, TASK_TYPES
from mjhop.feedback import StrideFeedback, load_feedback
from mjhop.gait import ORBITS_JSON
from mjhop.messages import plain
from mjhop.params import (
    GAIN_NAMES,
    MODEL_XML,
    SUPPORTED_SPEEDS,
    Gains,
    SettingError,
    check_setting,
    load_gains,
)

#: The largest ``reset_noise_scale``.
MAX_RESET_NOISE = 1.0
#: The longest ``control_dt`` (s): 10 000 MuJoCo steps at dt = 1e-4 in one env step.
MAX_CONTROL_DT = 1.0
#: The largest frame ``width`` and ``height`` (pixels).
MAX_FRAME_SIZE = 8192

ControlMode = Literal["residual", "torque", "speed"]
CONTROL_MODES: tuple[str, ...] = ("residual", "torque", "speed")
TASKS: tuple[str, ...] = tuple(TASK_TYPES)
RENDER_MODES: tuple[str, ...] = ("human", "rgb_array", "depth_array")
#: The contact models: MuJoCo's soft contact, or the paper's rigid one (:mod:`mjhop.sim.rigid`).
CONTACT_MODES: tuple[str, ...] = ("soft", "ideal")

#: Default time per env step in the torque modes (s): 100 MuJoCo steps at dt = 1e-4.
DEFAULT_CONTROL_DT = 0.01
#: Time per env step assumed in "speed" mode (s); the gait's period is 0.216-0.28 s.
NOMINAL_STRIDE_PERIOD = 0.27
#: Torque per unit action (N m) on (th12, th23, th_r) in "residual" mode; in "torque" mode the
#: default is the motors' torque limits (the MJCF's ``ctrlrange``), so the box maps onto them.
RESIDUAL_TORQUE_SCALE = (40.0, 40.0, 25.0)
DEFAULT_SIZE = 480


def _is_real(value: Any) -> bool:
    """A real number of Python or numpy, not a bool (``True`` is no speed or weight)."""
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(
        value, (bool, np.bool_)
    )


def _real(name: str, value: Any, what: str) -> float:
    """``value`` as a float, or a ValueError naming ``name`` and ``what`` is allowed."""
    if not _is_real(value):
        raise ValueError(f"{name}={plain(value)} must be {what}")
    try:
        return float(value)
    except OverflowError:  # an int beyond the largest float
        raise ValueError(f"{name}={plain(value)} must be {what}") from None


def speed_range(target: Any, what: str) -> tuple[float, float]:
    """(low, high) of a target speed or range, checked against SUPPORTED_SPEEDS.

    Parameters
    ----------
    target
        A speed (m/s) or a ``(low, high)`` range of speeds (m/s).
    what
        The argument's name, for the error message (e.g. ``"target_speed"``).

    Returns
    -------
    tuple[float, float]
        ``(low, high)`` in m/s; ``low == high`` for a single speed.

    Raises
    ------
    ValueError
        If ``target`` is neither a number nor a pair of numbers, is not finite, has
        ``low > high``, or leaves the supported range ``mjhop.params.SUPPORTED_SPEEDS``.
    """
    lo_ok, hi_ok = SUPPORTED_SPEEDS
    shape = f"a speed in m/s or a (low, high) range in [{lo_ok}, {hi_ok}] m/s"
    if _is_real(target):
        low = high = _real(what, target, shape)
    else:
        try:
            pair = list(target) if isinstance(target, (tuple, list, np.ndarray)) else None
        except TypeError:
            pair = None
        if pair is None or len(pair) != 2 or not all(_is_real(x) for x in pair):
            raise ValueError(f"{what}={plain(target)} must be {shape}")
        low, high = (_real(what, x, shape) for x in pair)
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise ValueError(f"{what}={plain(target)} must be finite with low <= high")
    if low < lo_ok or high > hi_ok:
        raise ValueError(
            f"{what}={plain(target)} m/s is outside the supported speed range "
            f"[{lo_ok}, {hi_ok}] m/s (mjhop.params.SUPPORTED_SPEEDS)"
        )
    return low, high


def _choice(name: str, value: Any, allowed: Sequence[str]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name}={value!r}: choose one of {', '.join(allowed)}")


def _non_negative(name: str, value: Any) -> float:
    what = "a finite, non-negative number"
    x = _real(name, value, what)
    if not (math.isfinite(x) and x >= 0):
        raise ValueError(f"{name}={plain(value)} must be {what}")
    return x


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={plain(value)} must be True or False")
    return bool(value)


def _path(name: str, value: Any, none: str) -> Path:
    """A path argument: a non-empty str or os.PathLike of str (``none``: what None means)."""
    text = os.fspath(value) if isinstance(value, (str, os.PathLike)) else None
    if not isinstance(text, str) or not text:
        raise ValueError(f"{name}={plain(value)} must be a file path (str or Path) or {none}")
    return Path(text)


def _frame_size(name: str, value: Any) -> int:
    if not (_is_real(value) and isinstance(value, (int, np.integer))) or not (
        1 <= value <= MAX_FRAME_SIZE
    ):
        raise ValueError(f"{name}={plain(value)} must be an integer in 1..{MAX_FRAME_SIZE} pixels")
    return int(value)


def _camera(value: Any) -> str | int | None:
    if value is None or isinstance(value, str):
        return value
    if _is_real(value) and isinstance(value, (int, np.integer)):
        return int(value)
    raise ValueError(
        f"camera={plain(value)} must be None (tracking), an MJCF camera's name or its id (int)"
    )


@dataclass(frozen=True)
class EnvConfig:
    """The validated arguments of :class:`mjhop.env.HopperEnv` (see its docstring).

    Parameters
    ----------
    target_speed
        ``(low, high)`` target speed range (m/s), sampled uniformly at every reset; ``low ==
        high`` for a fixed target.
    control
        The control mode: ``"residual"``, ``"torque"`` or ``"speed"``.
    task
        The task: ``"track"``, ``"schedule"``, ``"push"`` or ``"terrain"``.
    control_dt
        Time per env step in the torque modes (s), a multiple of the model's time step.
    xml_file
        The MJCF model.
    reset_noise_scale
        ``s`` of the reset noise ``U(-s, s)`` (non-negative).
    render_mode
        ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``.
    width
        Frame width (pixels).
    height
        Frame height (pixels).
    camera
        ``None`` (track the CoM from the side), or an MJCF camera's name or id (-1: free).
    gains
        The controller's gains.
    torque_scale
        Torque per unit action (N m) on (th12, th23, th_r); ``None``: the mode's default.
    normalize_action
        In ``"speed"`` mode, whether the action box is ``Box(-1, 1)`` mapped onto the supported
        speeds.
    scale_observation
        Whether the observation is scaled per entry (:mod:`mjhop.env.observation`).
    healthy_reward
        ``reward_survive`` of a step that does not terminate (non-negative).
    track_weight
        Weight of the tracking term ``reward_track`` (non-negative).
    ctrl_cost_weight
        Weight of the control cost ``reward_ctrl`` (non-negative).
    exclude_current_positions_from_observation
        Whether the observation leaves out x_A.
    orbits_file
        The periodic orbits the reset starts from (JSON); ``None``: the standing drop.
    feedback
        The stride feedback (:mod:`mjhop.feedback`) under the paper's law, or ``None``.
    contact
        ``"soft"`` (MuJoCo's contact) or ``"ideal"`` (the rigid engine, :mod:`mjhop.sim.rigid`).
    observation_extras
        The optional observation entries (:data:`mjhop.env.observation.OBSERVATION_EXTRAS`),
        in that tuple's order whatever order they were given in; ``()`` by default.
    """

    target_speed: tuple[float, float] = SUPPORTED_SPEEDS
    control: str = "residual"
    task: str = "track"
    control_dt: float = DEFAULT_CONTROL_DT
    xml_file: Path = MODEL_XML
    reset_noise_scale: float = 5e-3
    render_mode: str | None = None
    width: int = DEFAULT_SIZE
    height: int = DEFAULT_SIZE
    camera: str | int | None = None
    gains: Gains = field(default_factory=Gains)
    torque_scale: tuple[float, float, float] | None = None
    normalize_action: bool = False
    scale_observation: bool = False
    healthy_reward: float = 0.1
    track_weight: float = 1.0
    ctrl_cost_weight: float = 0.05
    exclude_current_positions_from_observation: bool = True
    orbits_file: Path | None = ORBITS_JSON
    #: the stride feedback (:mod:`mjhop.feedback`) under the paper's law, or None
    feedback: StrideFeedback | None = None
    contact: str = "soft"
    observation_extras: tuple[str, ...] = ()

    @classmethod
    def from_kwargs(cls, **kw: Any) -> EnvConfig:
        """Check and normalise the constructor's arguments (a ``ValueError`` has one line).

        Parameters
        ----------
        **kw
            Every argument of :class:`mjhop.env.HopperEnv`, by name. ``target_speed``
            ``None`` becomes the task's default range; ``gains`` may be a :class:`Gains`, a
            mapping of overrides of the default gains, a gains file or ``None`` (the
            defaults); paths may be strings.

        Returns
        -------
        EnvConfig
            The validated, normalised configuration.

        Raises
        ------
        ValueError
            If a value is not allowed: an unknown control mode, task or render mode, a
            negative or non-finite weight or noise scale, a target speed outside the supported
            range, a bad ``torque_scale``, a non-positive frame size, ``normalize_action``
            outside ``"speed"`` mode, or a ``feedback`` file that is not valid or does not
            cover the target speeds (:class:`mjhop.feedback.FeedbackError`).
        """
        _choice("control", kw["control"], CONTROL_MODES)
        _choice("task", kw["task"], TASKS)
        _choice("contact", kw.get("contact", "soft"), CONTACT_MODES)
        mode = kw["render_mode"]
        if mode is not None and mode not in RENDER_MODES:
            allowed = ", ".join(RENDER_MODES)
            raise ValueError(f"render_mode={mode!r}: choose None or one of {allowed}")
        for name in ("reset_noise_scale", "healthy_reward", "track_weight", "ctrl_cost_weight"):
            kw[name] = _non_negative(name, kw[name])
        dt = _real("control_dt", kw["control_dt"], "a time step in s")
        if not (math.isfinite(dt) and 0 < dt <= MAX_CONTROL_DT):
            raise ValueError(
                f"control_dt={plain(kw['control_dt'])} s must be positive and at most "
                f"{MAX_CONTROL_DT:g} s (a multiple of the model's time step)"
            )
        kw["control_dt"] = dt
        for name in ("normalize_action", "scale_observation",
                     "exclude_current_positions_from_observation"):  # fmt: skip
            kw[name] = _flag(name, kw[name])
        kw["camera"] = _camera(kw["camera"])
        kw["observation_extras"] = _extras(kw.get("observation_extras", ()))
        if kw["reset_noise_scale"] > MAX_RESET_NOISE:
            raise ValueError(
                f"reset_noise_scale={plain(kw['reset_noise_scale'])} must be at most "
                f"{MAX_RESET_NOISE:g} (rad, rad/s: the noise on the start state; beyond, the "
                "hopper starts in the ground or tumbling)"
            )
        if kw["target_speed"] is None:
            kw["target_speed"] = SCHEDULE_RANGE if kw["task"] == "schedule" else SUPPORTED_SPEEDS
        kw["target_speed"] = speed_range(kw["target_speed"], "target_speed")
        gains = kw["gains"]
        if not (gains is None or isinstance(gains, (Gains, Mapping, str, os.PathLike))):
            raise ValueError(
                f"gains={plain(gains)} must be a Gains, a mapping of gain names to numbers, a "
                "gains file or None (the defaults)"
            )
        if isinstance(gains, (str, os.PathLike)):
            gains = load_gains(_path("gains", gains, "a Gains"))
        if isinstance(gains, Mapping):
            unknown = sorted(set(gains) - set(GAIN_NAMES))
            if unknown:
                raise ValueError(f"gains: unknown gain(s) {unknown}; known: {list(GAIN_NAMES)}")
            try:  # the checks of --set NAME=VALUE: the same gains refused as on the command line
                gains = Gains().with_(**{k: check_setting(k, v) for k, v in gains.items()})
            except (SettingError, TypeError, OverflowError) as exc:
                raise ValueError(f"gains: {exc}") from None
        kw["gains"] = gains or Gains()
        none = "None (the package's model)"
        kw["xml_file"] = (
            MODEL_XML if kw["xml_file"] is None else _path("xml_file", kw["xml_file"], none)
        )
        if not kw["xml_file"].is_file():
            raise ValueError(
                f"xml_file={str(kw['xml_file'])!r} is not a file; give an MJCF or {none}"
            )
        if kw["orbits_file"] is not None:
            kw["orbits_file"] = _path("orbits_file", kw["orbits_file"], "None (the standing drop)")
            if kw["orbits_file"] != ORBITS_JSON and not kw["orbits_file"].is_file():
                raise ValueError(
                    f"orbits_file={str(kw['orbits_file'])!r} does not exist; give a gait table "
                    "or None (the standing drop)"
                )
        kw["torque_scale"] = _torque_scale(kw["torque_scale"])
        feedback = kw.get("feedback")
        if isinstance(feedback, (str, Path)):
            feedback = load_feedback(feedback)
        elif feedback is not None and not isinstance(feedback, StrideFeedback):
            raise ValueError(
                f"feedback={plain(feedback)} must be a feedback file's path, a StrideFeedback "
                "or None"
            )
        if feedback is not None:
            for v in kw["target_speed"]:
                feedback.check(v)
        kw["feedback"] = feedback
        kw["width"], kw["height"] = (
            _frame_size("width", kw["width"]),
            _frame_size("height", kw["height"]),
        )
        if kw["normalize_action"] and kw["control"] != "speed":
            raise ValueError(
                "normalize_action=True applies to control='speed' (the torque modes' action "
                "box is already Box(-1, 1))"
            )
        return cls(**kw)


def _extras(value: Any) -> tuple[str, ...]:
    """The optional observation entries, checked, in :data:`OBSERVATION_EXTRAS`'s order."""
    allowed = ", ".join(OBSERVATION_EXTRAS)
    names = [value] if isinstance(value, str) else value
    if not isinstance(names, (tuple, list)) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"observation_extras={plain(value)} must be a list of names of {allowed}")
    unknown = [n for n in names if n not in OBSERVATION_EXTRAS]
    if unknown or len(set(names)) != len(names):
        raise ValueError(f"observation_extras={plain(value)}: each of {allowed} at most once")
    return tuple(n for n in OBSERVATION_EXTRAS if n in names)


def _torque_scale(scale: Any) -> tuple[float, float, float] | None:
    if scale is None:
        return None
    entries: list[Any] = list(scale) if isinstance(scale, (tuple, list, np.ndarray)) else [scale]
    try:
        if not all(_is_real(x) for x in entries):
            raise TypeError
        values = np.array([float(x) for x in entries], dtype=np.float64)
        arr = np.broadcast_to(values, (3,))
    except (TypeError, ValueError, OverflowError):
        raise ValueError(
            f"torque_scale={plain(scale)} must be one or three numbers (N m)"
        ) from None
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
        raise ValueError(f"torque_scale={plain(scale)} must be positive and finite")
    return (float(arr[0]), float(arr[1]), float(arr[2]))
