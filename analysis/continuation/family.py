"""The gait as a parametrised map family: its relative periodic orbit is a fixed point.

A :class:`Setting` is everything the orbit depends on: v_d and the overrides of gains and
spring parameters (:data:`mjhop.params.SETTABLE`). :func:`build_map` makes the lift-off map of
the reference model (its :class:`~mjhop.params.HopperParams` with the springs replaced) or of
MuJoCo (the compiled model patched) at a setting.

:class:`GaitFamily` is the :class:`mjhop.analysis.continuation.engine.Family` of the relative
periodic orbit
along a path of settings p -> Setting (one parameter, or a homotopy between two settings):
the unknowns u are the coordinates Newton shooting solves for (:mod:`mjhop.analysis.floquet.orbit`:
the
map's ``fd_coords`` but x_A; x_A is held and the coordinates not solved for are kept from
the template state, which is on the section), so that F(u, p) = P(x(u), p) - x(u) on them is
the fixed-point condition modulo the x_A shift. F_u is (DP - I) on the unknowns (DP by the
map's best method: saltation for the reference, finite differences for MuJoCo), F_p a forward
difference in p. The nontrivial multipliers are the controlled and internal ones of
:func:`mjhop.analysis.floquet.multipliers.analyse`. With ``iterations = 2`` the map is P o P (DP
and dDP/dP_sigma
composed by the chain rule), the period-2 gait.

Margins (the hybrid events that end a branch): the toe apex (grazing: the tiptoe's apex going
to 0) and, on the reference model with ``stop_at_friction``, the MJCF's friction coefficient
(1.5) less the one the no-slip stance needs
(:func:`mjhop.analysis.maps.reference.hybrid.required_friction`;
otherwise an event, located but not ending the branch). A stride that cannot be completed (a
touchdown or lift-off that becomes ill-posed: lambda_z's sign; a fall) raises
:class:`~mjhop.analysis.continuation.engine.BranchEnd` with its reason.

With a stride feedback (:mod:`mjhop.feedback`) the family is the closed loop's
(:func:`build_map`'s ``feedback``). Its law is defined at v_d within its nodes, about the nominal
inputs u*(v_d) the file records: :func:`check_covered` refuses a continued v_d outside the
nodes and a continued parameter that is one of the law's inputs (the nodes hold it at u*),
rather than extrapolate. A parameter the law does not depend on (P_sigma, a damping, a spring)
may vary: the closed loop is then the file's law as it is on the changed hopper.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from mjhop.analysis.continuation.engine import BranchEnd, Evaluation, OutsideDomain
from mjhop.analysis.floquet.monodromy import FD_EPS, Monodromy, default_method, linearize
from mjhop.analysis.floquet.multipliers import Floquet, analyse
from mjhop.analysis.maps.feedback import ClosedLoopMap
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.analysis.maps.poincare import X_A, PoincareMap, StrideError, StrideInfo
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.feedback import FeedbackError, StrideFeedback
from mjhop.ideal import tiptoe_friction
from mjhop.params import (
    MODEL_XML,
    SETTABLE,
    Gains,
    HopperParams,
    apply_gains,
    apply_params,
    check_setting,
    load_model,
    spring_settings,
)
from mjhop.pool import Workers

MODEL_NAMES = ("reference", "mujoco")
#: What a continuation may vary: the target speed or any settable gain or spring parameter.
PARAMETERS = ("v_d", *SETTABLE)
#: The labels of the multipliers a branch's stability and test functions use.
NONTRIVIAL = ("controlled", "internal")
#: The margin of the friction the no-slip stance needs (reference model only).
FRICTION_MARGIN = "MJCF friction - required friction"


@dataclass(frozen=True)
class Setting:
    """v_d (m/s) and the overrides (name -> value) of gains and springs.

    Attributes
    ----------
    v_d
        Target speed (m/s).
    values
        The overrides: a settable gain or spring parameter's name -> its value.
    """

    v_d: float
    values: Mapping[str, float] = field(default_factory=dict)

    def get(self, name: str) -> float:
        """The value of a parameter of :data:`PARAMETERS` at this setting (default if unset).

        Parameters
        ----------
        name
            ``v_d`` or a name of :data:`mjhop.params.SETTABLE`.

        Returns
        -------
        float
            Its override, else the default gain or the MJCF's spring parameter.

        Raises
        ------
        ValueError
            If ``name`` is not one of :data:`PARAMETERS`.
        """
        if name == "v_d":
            return self.v_d
        if name not in SETTABLE:
            raise ValueError(f"unknown parameter {name!r}; known: {', '.join(PARAMETERS)}")
        if name in self.values:
            return float(self.values[name])
        gains = Gains().as_dict()
        return gains[name] if name in gains else float(getattr(_mjcf_params(), name))

    def with_(self, name: str, value: float) -> Setting:
        """This setting with one parameter changed.

        Parameters
        ----------
        name
            ``v_d`` or a name of :data:`mjhop.params.SETTABLE`.
        value
            Its new value.

        Returns
        -------
        Setting
            A new setting (this one is unchanged).

        Raises
        ------
        mjhop.params.SettingError
            If ``name`` is not settable or ``value`` is nonphysical
            (:func:`mjhop.params.check_setting`).
        """
        if name == "v_d":
            return Setting(float(value), self.values)
        return Setting(self.v_d, {**self.values, name: check_setting(name, value)})

    def lerp(self, other: Setting, theta: float) -> Setting:
        """The setting a fraction theta of the way to another (every parameter linearly, as
        (1 - theta) a + theta b: exactly ``other``'s values at theta = 1).

        Parameters
        ----------
        other
            The setting at theta = 1.
        theta
            The fraction of the way (0: this setting).

        Returns
        -------
        Setting
            v_d and the parameters overridden in either setting, interpolated.
        """
        names = set(self.values) | set(other.values)

        def mix(a: float, b: float) -> float:
            return (1.0 - theta) * a + theta * b

        values = {n: mix(self.get(n), other.get(n)) for n in sorted(names)}
        return Setting(mix(self.v_d, other.v_d), values)

    def as_dict(self) -> dict[str, float]:
        """v_d and every gain and spring parameter in effect.

        Returns
        -------
        dict[str, float]
            ``v_d`` and each name of :data:`mjhop.params.SETTABLE` -> its value.
        """
        return {"v_d": self.v_d, **{n: self.get(n) for n in SETTABLE}}


@functools.cache
def _mjcf_params() -> HopperParams:
    return HopperParams.from_model(load_model())


@functools.cache
def mjcf_friction() -> float:
    """The tiptoe-floor friction coefficient of the MJCF (its contact pair).

    Returns
    -------
    float
        The pair's sliding friction coefficient.
    """
    return tiptoe_friction(mujoco.MjModel.from_xml_path(str(MODEL_XML)))


def check_covered(feedback: StrideFeedback, name: str, values: Sequence[float]) -> None:
    """Raise a one-line FeedbackError unless the feedback's nodes cover parameter ``name`` at
    every one of ``values`` (see the module docstring): v_d within the nodes; not one of the
    law's inputs (the nodes hold those at u*).

    Parameters
    ----------
    feedback
        The stride feedback.
    name
        The parameter continued (one of :data:`PARAMETERS`).
    values
        The values it takes (its ends suffice: v_d's coverage is an interval).

    Raises
    ------
    FeedbackError
        A v_d outside the nodes, or ``name`` an input of the law.
    """
    if name == "v_d":
        for v in values:
            feedback.check(float(v))
    elif name in feedback.inputs:
        u = feedback.u_star[:, feedback.inputs.index(name)]
        lo, hi = min(values), max(values)
        raise FeedbackError(
            f"{name} = {lo:g} .. {hi:g} is not covered by the feedback's nodes: they hold the "
            f"input {name} at u* = {u.min():g} .. {u.max():g} (continue v_d, or a parameter "
            f"the law does not correct)"
        )


def build_map(model: str, setting: Setting, feedback: StrideFeedback | None = None) -> PoincareMap:
    """The lift-off map of a model at a setting.

    Parameters
    ----------
    model
        "reference" or "mujoco".
    setting
        v_d and the overrides of gains and springs.
    feedback
        A stride feedback (:mod:`mjhop.feedback`): the closed loop's map (MuJoCo: the
        simulator option; the reference: :class:`~mjhop.analysis.maps.feedback.ClosedLoopMap`,
        the file's law as it is, x_hat* included); None: the paper's controller.

    Returns
    -------
    PoincareMap
        A :class:`~mjhop.analysis.maps.reference.ReferenceMap` (its
        :class:`~mjhop.params.HopperParams` with the springs replaced) or a
        :class:`~mjhop.analysis.maps.mujoco.MuJoCoMap` (the compiled model patched).

    Raises
    ------
    ValueError
        If ``model`` is not one of :data:`MODEL_NAMES`, or an override is nonphysical.
    """
    gains = apply_gains(Gains(), setting.values)
    if model == "reference":
        params = apply_params(_mjcf_params(), setting.values)
        ref = ReferenceMap(params, gains, setting.v_d)
        return ref if feedback is None else ClosedLoopMap(ref, feedback)
    if model == "mujoco":
        springs = spring_settings(setting.values)
        return MuJoCoMap(gains, setting.v_d, springs=springs, feedback=feedback)
    raise ValueError(f"unknown model {model!r}; choose one of {list(MODEL_NAMES)}")


@dataclass(frozen=True)
class GaitPoint:
    """What the family records at a point: the full lift-off state, the strides (one per
    iteration), the labelled multipliers (None without derivatives).

    Attributes
    ----------
    x_hat
        The full lift-off state, shape (13,): [q, qdot, K_v].
    strides
        The record of each stride, one per iteration.
    floquet
        The labelled multipliers (None without derivatives).
    """

    x_hat: np.ndarray
    strides: tuple[StrideInfo, ...]
    floquet: Floquet | None

    @property
    def period(self) -> float:
        """The period (s): the strides' periods summed."""
        return sum(s.period for s in self.strides)

    @property
    def toe_apex(self) -> float:
        """The lowest toe apex (m) of the strides."""
        return min(s.toe_apex for s in self.strides)

    @property
    def required_friction(self) -> float | None:
        """The largest friction coefficient the strides need (None if a stride's is unknown)."""
        values = [s.required_friction for s in self.strides]
        return None if any(v is None for v in values) else max(v for v in values if v is not None)


Path = Callable[[float], Setting]


def parameter_path(base: Setting, name: str) -> Path:
    """p -> ``base`` with parameter ``name`` = p.

    Parameters
    ----------
    base
        The setting of the other parameters.
    name
        The parameter varied, one of :data:`PARAMETERS`.

    Returns
    -------
    Path
        The function p -> Setting.

    Raises
    ------
    ValueError
        If ``name`` is not one of :data:`PARAMETERS`.
    """
    if name not in PARAMETERS:
        raise ValueError(f"unknown parameter {name!r}; known: {', '.join(PARAMETERS)}")
    return lambda p: base.with_(name, p)


class GaitFamily:
    """The relative periodic orbit of ``model`` along ``path`` (see the module docstring).

    Parameters
    ----------
    model
        "reference" or "mujoco".
    path
        The settings along the branch: p -> Setting.
    template
        A lift-off state, shape (13,), whose x_A and unsolved coordinates are kept.
    iterations
        Strides per map: 1 for P, 2 for P o P (the period-2 gait).
    workers
        Processes for finite differences (1: in process).
    stop_at_friction
        End the branch where the required friction reaches the MJCF's (else that crossing is
        an event: located and reported, the branch goes on; the rigid model stays well-posed,
        only its no-slip assumption stops being what MuJoCo's friction cone can hold).
    feedback
        A stride feedback: the family of the closed loop (None: the paper's controller). A
        setting outside its nodes is outside the family's domain.
    """

    def __init__(
        self,
        model: str,
        path: Path,
        template: np.ndarray,
        iterations: int = 1,
        workers: Workers = 1,
        stop_at_friction: bool = False,
        feedback: StrideFeedback | None = None,
    ) -> None:
        self.model = model
        self.feedback = feedback
        self.stop_at_friction = stop_at_friction
        self.path = path
        self.template = np.asarray(template, dtype=float).copy()
        self.iterations = iterations
        self.workers = workers
        self._maps: dict[float, PoincareMap] = {}
        fd = MuJoCoMap.fd_coords if model == "mujoco" else ReferenceMap.fd_coords
        self.idx = [j for j in fd if j != X_A]

    @property
    def dim(self) -> int:
        """The number of unknowns u."""
        return len(self.idx)

    def map_at(self, p: float) -> PoincareMap:
        """The lift-off map at ``path(p)`` (cached).

        Parameters
        ----------
        p
            The path's parameter.

        Returns
        -------
        PoincareMap
            The map of :func:`build_map`.

        Raises
        ------
        OutsideDomain
            If the setting at p is nonphysical.
        """
        if p not in self._maps:
            if len(self._maps) > 16:
                self._maps.clear()
            try:
                self._maps[p] = build_map(self.model, self.path(p), self.feedback)
            except FeedbackError as exc:
                raise OutsideDomain("outside the feedback's nodes", str(exc)) from None
            except ValueError as exc:
                raise OutsideDomain("nonphysical parameter", str(exc)) from None
        return self._maps[p]

    def embed(self, u: np.ndarray) -> np.ndarray:
        """The full lift-off state of the unknowns.

        Parameters
        ----------
        u
            The unknowns, shape (:attr:`dim`,).

        Returns
        -------
        numpy.ndarray
            The template with the unknowns' coordinates replaced by u, shape (13,).
        """
        x = self.template.copy()
        x[self.idx] = u
        return x

    def doubled(self) -> GaitFamily:
        """The family of P o P (its fixed points are P's period-2 points).

        Returns
        -------
        GaitFamily
            The same family with twice the iterations.
        """
        return GaitFamily(
            self.model,
            self.path,
            self.template,
            2 * self.iterations,
            self.workers,
            self.stop_at_friction,
            self.feedback,
        )

    def _iterate(self, x: np.ndarray, p: float) -> tuple[np.ndarray, list[StrideInfo]]:
        pmap = self.map_at(p)
        strides = []
        for _ in range(self.iterations):
            x, info = pmap(x)
            strides.append(info)
        return x, strides

    def _linearised(
        self, x: np.ndarray, p: float
    ) -> tuple[np.ndarray, list[StrideInfo], Monodromy]:
        pmap = self.map_at(p)
        method = default_method(pmap)
        strides = []
        DP, dDP = np.eye(len(x)), np.zeros((len(x), len(x)))
        for _ in range(self.iterations):
            x, info, mono = linearize(pmap, x, method, self.workers)
            DP, dDP = mono.DP @ DP, mono.dDP_dPsigma @ DP + mono.DP @ dDP
            strides.append(info)
        return x, strides, Monodromy(DP, dDP, method, 0.0)

    def _dp(self, x0: np.ndarray, p: float, image: np.ndarray) -> np.ndarray:
        """F_p by a forward difference from ``image`` = P(x0, p), step h = FD_EPS (1 + |p|):
        error O(h) (about 1e-6 relative), which is enough, because F_p only orients the tangent
        and enters the chord matrix; the points themselves are corrected to the tolerance."""
        h = FD_EPS * (1.0 + abs(p))
        return (self._iterate(x0, p + h)[0] - image)[self.idx] / h

    def evaluate(self, u: np.ndarray, p: float, derivatives: bool = True) -> Evaluation:
        """The family at (u, p): F on the unknowns, F_u, F_p, multipliers, margins and events.

        Parameters
        ----------
        u
            The unknowns, shape (:attr:`dim`,).
        p
            The path's parameter.
        derivatives
            Compute F_u, F_p and the multipliers (else they are None and empty).

        Returns
        -------
        Evaluation
            The evaluation, its ``data`` the :class:`GaitPoint`.

        Raises
        ------
        BranchEnd
            If a stride cannot be completed (its reason).
        OutsideDomain
            If the setting at p is nonphysical.
        """
        x0 = self.embed(u)
        try:
            if derivatives:
                x, strides, mono = self._linearised(x0, p)
                fl: Floquet | None = analyse(mono)
                F_u = mono.DP[np.ix_(self.idx, self.idx)] - np.eye(self.dim)
                F_p: np.ndarray | None = self._dp(x0, p, x)
            else:
                x, strides = self._iterate(x0, p)
                fl, F_u, F_p = None, None, None
        except StrideError as exc:
            raise BranchEnd(exc.reason, exc.detail) from None
        point = GaitPoint(x0, tuple(strides), fl)
        margins = {"toe apex (grazing)": point.toe_apex}
        events: dict[str, float] = {}
        if point.required_friction is not None:
            friction = mjcf_friction() - point.required_friction
            (margins if self.stop_at_friction else events)[FRICTION_MARGIN] = friction
        mu = np.array([] if fl is None else [m.mu for m in fl.multipliers if m.label in NONTRIVIAL])
        return Evaluation((x - x0)[self.idx], F_u, F_p, mu, margins, events, point)
