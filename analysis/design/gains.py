"""Gain design: the controller gains that minimise the worst nontrivial Floquet multiplier.

The objective of a gain set g is the worst nontrivial |mu| (controlled or internal, eq. 28,
:func:`mjhop.analysis.floquet.multipliers.analyse`) over a grid of target speeds v_d, on the
reference model's
exact saltation monodromy (eqs. 26-27): J(g) = max_v max_{mu nontrivial} |mu(v, g)|. Below 1
every speed's gait is stable; J is the stride-to-stride contraction of the slowest mode.

Orbits: each candidate's orbit at every speed is continued from the nearest candidate already
evaluated (in the optimiser's scaled coordinates): one stride from that orbit, then Newton
shooting at the new gains (:func:`mjhop.analysis.floquet.orbit.periodic_orbit`); if Newton fails,
the
homotopy of :func:`mjhop.analysis.continuation.branches.homotopy` from that orbit. Nothing is
re-settled
from the standing drop. A candidate where some speed has no orbit scores +inf.

Constraint: the reference model assumes a stance without slip; where the friction it needs
(max |lambda_x / lambda_z|) exceeds the MJCF's coefficient (1.5), MuJoCo slips and its gait is
another one. The optimiser minimises J plus that excess (an exact penalty), the cap raised at a
speed where the start's own orbit already needs more (the paper's gains at -0.65 m/s).

Optimiser: Nelder-Mead (scipy) in the scaled coordinates y of :class:`Space`, restarted from
its best point with a fresh simplex until a restart no longer improves J. J is nonsmooth: a
maximum over speeds and modes (kinks where the worst one changes) of eigenvalue moduli (not
Lipschitz where eigenvalues collide into a complex pair, as the controlled and internal pairs
do). Gradient methods stall on such kinks; a simplex method needs only values, and its
restarts re-orient the simplex after it collapses on a kink. There are no random numbers: the
same inputs give the same design bit for bit.

:data:`BOUNDS` are the physical bounds of each gain, each with its reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg
from scipy.optimize import minimize

from mjhop.analysis.continuation.branches import homotopy, orbit_at
from mjhop.analysis.continuation.family import Setting, build_map, mjcf_friction
from mjhop.analysis.floquet.monodromy import Monodromy, linearize
from mjhop.analysis.floquet.multipliers import ANALYSED_COORDS, Floquet, analyse
from mjhop.analysis.floquet.orbit import NoOrbitError, periodic_orbit
from mjhop.analysis.robustness import gsn
from mjhop.messages import plain
from mjhop.params import GAIN_NAMES, Gains, SettingError
from mjhop.pool import Workers

#: The names of x_hat's coordinates (eq. 23), for eigenvectors.
STATE_NAMES = ("x_A", "z_A", "th1", "th12", "th23", "th_r", "xdot_A", "zdot_A", "th1dot",
               "th12dot", "th23dot", "th_rdot", "K_v")  # fmt: skip
NONTRIVIAL = ("controlled", "internal")
#: The objectives ``design`` offers: ``spectral`` (J above) and ``gsn`` (:func:`speed_gsn`).
OBJECTIVES = ("spectral", "gsn")


@dataclass(frozen=True)
class Bound:
    """The interval a gain is designed in (its SI unit as the gains file's) and why.

    Attributes
    ----------
    lo
        The lower bound.
    hi
        The upper bound.
    why
        The physical reason for the interval.
    """

    lo: float
    hi: float
    why: str


#: Physical bounds of the ten gains. The torque a gain commands must stay within the motors'
#: limits (MJCF ctrlrange, 500 N m) at the joint rates of a stride; dampers and loop gains
#: stay positive (negative damping pumps energy in); E0 keeps the hop of the paper's size.
BOUNDS: dict[str, Bound] = {
    "D_B": Bound(0.3, 30.0, "ankle flight damper (11): 500 N m at 17-1700 rad/s"),
    "D_C": Bound(1.0, 100.0, "knee flight damper (12): 500 N m at 5-500 rad/s"),
    "P": Bound(100.0, 5000.0, "tiptoe placement stiffness (13): 500 N m at 0.1-5 m error"),
    "D": Bound(6.0, 300.0, "tiptoe placement damping (13): 500 N m at 1.7-83 m/s"),
    "P_Pi": Bound(0.0005, 0.012, "x_Delta per Pi_A (14): at most ~0.1 m shift at 8 kg m^2/s"),
    "E0": Bound(677.0, 698.0, "target energy (15)-(16): -10..+10 J, the CoM height +-15 mm"),
    "P_E": Bound(1.0, 100.0, "energy gain (15)-(16): 500 N m at 5-500 J energy error"),
    "P_r": Bound(10.0, 1000.0, "wheel spring (17): 500 N m at 0.5-50 rad"),
    "D_r": Bound(2.0, 200.0, "wheel damper (17): 500 N m at 2.5-250 rad/s"),
    "P_sigma": Bound(0.02, 1.0, "speed-loop gain (22): a K_v step of 2-100 % of sigma"),
}


def parse_names(text: str | None) -> tuple[str, ...]:
    """``NAME,...`` -> the gains to design (None: all ten), or a SettingError naming the bad
    or repeated one.

    Parameters
    ----------
    text
        Comma-separated gain names (``--gains``), or None.

    Returns
    -------
    tuple of str
        The names, in the order given (all of :data:`mjhop.params.GAIN_NAMES` for None).

    Raises
    ------
    SettingError
        If a name is not a gain, or a gain is named twice.
    """
    if text is None:
        return GAIN_NAMES
    names = tuple(n.strip() for n in text.split(","))
    for n in names:
        if n not in GAIN_NAMES:
            raise SettingError(f"--gains {n!r} is not a gain; choose from {', '.join(GAIN_NAMES)}")
    if len(set(names)) != len(names):
        raise SettingError(f"--gains {text!r} names a gain twice")
    return names


@dataclass(frozen=True)
class Space:
    """Scaled coordinates y in [0, 1]^n of the designed gains: y = log(g / lo) / log(hi / lo)
    (a gain's effect scales with its size, so equal steps in y are equal ratios), the other
    gains held at ``base``.

    Attributes
    ----------
    names
        The designed gains, one coordinate of y each.
    base
        The gain set that supplies the other gains (and the start).

    Raises
    ------
    SettingError
        If a designed gain of ``base`` lies outside its :data:`BOUNDS`.
    """

    names: tuple[str, ...]
    base: Gains

    def __post_init__(self) -> None:
        for n in self.names:
            b, g = BOUNDS[n], getattr(self.base, n)
            if not b.lo <= g <= b.hi:
                raise SettingError(f"start {n}={plain(g)} lies outside its bounds [{b.lo}, {b.hi}]")

    def y(self, gains: Gains) -> np.ndarray:
        """The scaled coordinates of a gain set.

        Parameters
        ----------
        gains
            The gain set; only the designed gains are read.

        Returns
        -------
        numpy.ndarray
            y, shape (n,) for the n designed gains (in [0, 1] within the bounds).
        """
        return np.array([_scale(n, getattr(gains, n)) for n in self.names])

    def gains(self, y: np.ndarray) -> Gains:
        """The gain set at scaled coordinates ``y`` (each clipped to [0, 1], i.e. to the bounds).

        Parameters
        ----------
        y
            Scaled coordinates, shape (n,) for the n designed gains.

        Returns
        -------
        Gains
            ``base`` with the designed gains replaced.
        """
        values = {}
        for n, yi in zip(self.names, y, strict=True):
            b = BOUNDS[n]
            values[n] = b.lo * (b.hi / b.lo) ** float(np.clip(yi, 0.0, 1.0))
        return self.base.with_(**values)


def _scale(name: str, value: float) -> float:
    b = BOUNDS[name]
    return math.log(value / b.lo) / math.log(b.hi / b.lo)


@dataclass(frozen=True)
class SpeedPoint:
    """The orbit at one speed: its lift-off state, DP (saltation) and labelled multipliers.

    Attributes
    ----------
    v_d
        The target speed (m/s).
    x_hat
        The orbit's lift-off state x_hat = [q, qdot, K_v], shape (13,).
    mono
        Its monodromy DP.
    floquet
        Its labelled Floquet multipliers.
    required_friction
        The friction the stance needs, max |lambda_x / lambda_z| (None if not known).
    """

    v_d: float
    x_hat: np.ndarray
    mono: Monodromy
    floquet: Floquet
    required_friction: float | None = None

    def abs_of(self, label: str) -> float:
        """The largest |mu| of the multipliers with one label.

        Parameters
        ----------
        label
            A multiplier label, e.g. ``controlled`` or ``internal``.

        Returns
        -------
        float
            The largest modulus among them.
        """
        return max(abs(m.mu) for m in self.floquet.of(label))

    @property
    def worst(self) -> float:
        """The worst nontrivial |mu|: the larger of the controlled and internal ones."""
        return max(self.abs_of(label) for label in NONTRIVIAL)


@dataclass(frozen=True)
class Candidate:
    """A gain set and its orbits at every speed (``points``), or why it has none.

    Attributes
    ----------
    gains
        The gain set.
    points
        Its orbit at every design speed, in the order of the speeds (empty if it has none).
    failure
        Why it has no orbits ("" if it has them).
    gsn
        Per speed, :func:`speed_gsn` (filled for the ``gsn`` objective only).
    """

    gains: Gains
    points: tuple[SpeedPoint, ...] = ()
    failure: str = ""
    #: Per speed, :func:`speed_gsn` (filled for the ``gsn`` objective only).
    gsn: tuple[dict[str, float], ...] = ()

    @property
    def objective(self) -> float:
        """J: the worst nontrivial |mu| over the speeds (+inf without orbits)."""
        return max(p.worst for p in self.points) if self.points else math.inf


def _setting(v_d: float, gains: Gains) -> Setting:
    return Setting(float(v_d), gains.as_dict())


def speed_point(model: str, v_d: float, gains: Gains, x_hat: np.ndarray) -> SpeedPoint:
    """The point at an orbit ``x_hat`` (DP by the model's best method at that state).

    Parameters
    ----------
    model
        ``reference`` (DP by saltation) or ``mujoco`` (DP by finite differences).
    v_d
        The target speed (m/s).
    gains
        The gain set.
    x_hat
        The orbit's lift-off state, shape (13,).

    Returns
    -------
    SpeedPoint
        The point with its monodromy, multipliers and required friction.
    """
    pmap = build_map(model, _setting(v_d, gains))
    _, info, mono = linearize(pmap, x_hat, "saltation" if model == "reference" else "fd", 1)
    return SpeedPoint(float(v_d), x_hat, mono, analyse(mono), info.required_friction)


def continue_point(model: str, start: SpeedPoint, gains_from: Gains, gains_to: Gains) -> SpeedPoint:
    """The orbit at ``gains_to`` continued from ``start`` (the orbit at ``gains_from``): one
    stride and Newton (its last DP is the orbit's, for the saltation method); if Newton fails,
    the homotopy between the two gain sets.

    Parameters
    ----------
    model
        ``reference`` or ``mujoco``.
    start
        The orbit at ``gains_from``.
    gains_from
        The gain set of ``start``.
    gains_to
        The gain set to continue to.

    Returns
    -------
    SpeedPoint
        The orbit at ``gains_to``, at the speed of ``start``.

    Raises
    ------
    NoOrbitError
        If the homotopy ends before ``gains_to`` (the :class:`Designer` scores that
        candidate +inf).
    """
    pmap = build_map(model, _setting(start.v_d, gains_to))
    try:
        orbit = periodic_orbit(pmap, start.x_hat, settle_tols=(math.inf,), workers=1)
    except NoOrbitError:
        a, b = _setting(start.v_d, gains_from), _setting(start.v_d, gains_to)
        x = homotopy(model, a, start.x_hat, b, 1, "the nearest candidate")[0]
        return speed_point(model, start.v_d, gains_to, x)
    if orbit.mono is None:
        return speed_point(model, start.v_d, gains_to, orbit.x_hat)
    fl, friction = analyse(orbit.mono), orbit.info.required_friction
    return SpeedPoint(start.v_d, orbit.x_hat, orbit.mono, fl, friction)


def speed_gsn(point: SpeedPoint, gains: Gains) -> dict[str, float]:
    """The gait sensitivity norm (Hobbelen and Wisse; :mod:`mjhop.analysis.robustness.gsn`) of the
    stride's mean
    speed, the quantity the speed loop (18)-(22) holds, for a unit ground step (m/s per m) and a
    unit push on the upper body (m/s per N s), on the reference model's linearised stride map
    at the point's orbit.

    Parameters
    ----------
    point
        The orbit (its speed and lift-off state, the start of Newton's shooting).
    gains
        The gain set of the orbit.

    Returns
    -------
    dict of str to float
        The GSN per disturbance of :data:`mjhop.analysis.robustness.gsn.DISTURBANCES`.
    """
    model = build_map("reference", _setting(point.v_d, gains))
    assert isinstance(model, gsn.ReferenceMap)
    orbit = periodic_orbit(model, point.x_hat, settle_tols=(math.inf,), workers=1)
    lin = gsn.linear_stride_map(model, orbit)
    k = gsn.INDICATORS.index("speed")
    return {d: float(lin.gsn(d)[k]) for d in gsn.DISTURBANCES}


def first_candidate(model: str, speeds: Sequence[float], gains: Gains) -> Candidate:
    """The start: the orbits at ``gains`` by homotopy from the known default-gain orbits.

    Parameters
    ----------
    model
        ``reference`` or ``mujoco``.
    speeds
        The design speeds v_d (m/s).
    gains
        The start's gain set.

    Returns
    -------
    Candidate
        ``gains`` with its orbit at every speed.

    Raises
    ------
    NoOrbitError
        If the homotopy from the known orbit ends before ``gains`` at some speed.
    """
    changes = {k: v for k, v in gains.as_dict().items() if v != getattr(Gains(), k)}
    points = [
        speed_point(model, v, gains, orbit_at(model, Setting(float(v), changes))[0]) for v in speeds
    ]
    return Candidate(gains, tuple(points))


@dataclass
class Designer:
    """The objective J over ``space`` with the archive of evaluated candidates (each new one
    continued from the nearest feasible one).

    Attributes
    ----------
    space
        The designed gains and their scaled coordinates.
    start
        The start candidate (:func:`first_candidate`); its GSN is filled in for ``gsn``.
    model
        The model the orbits are found on.
    log
        Called with the evaluation count and the candidate after every evaluation (None: not
        called).
    archive
        The scaled coordinates and candidate of every evaluation with orbits, the start first.
    evaluations
        The number of evaluations so far.
    objective_name
        One of :data:`OBJECTIVES`: ``spectral`` (J) or ``gsn``.

    Raises
    ------
    SettingError
        If ``objective_name`` is not one of :data:`OBJECTIVES`.
    """

    space: Space
    start: Candidate
    model: str = "reference"
    log: Callable[[int, Candidate], None] | None = None
    archive: list[tuple[np.ndarray, Candidate]] = field(default_factory=list)
    evaluations: int = 0
    objective_name: str = "spectral"

    def __post_init__(self) -> None:
        if self.objective_name not in OBJECTIVES:
            raise SettingError(
                f"objective {self.objective_name!r}: choose one of {', '.join(OBJECTIVES)}"
            )
        self.start = self._with_gsn(self.start)
        self.archive.append((self.space.y(self.start.gains), self.start))

    def _with_gsn(self, cand: Candidate) -> Candidate:
        """The candidate with its GSN per speed, for the ``gsn`` objective (else as it is)."""
        if self.objective_name != "gsn" or not cand.points or cand.gsn:
            return cand
        return replace(cand, gsn=tuple(speed_gsn(p, cand.gains) for p in cand.points))

    def value(self, cand: Candidate) -> float:
        """The objective of a candidate. ``spectral``: J. ``gsn``: the worst over the speeds and
        both disturbances of the speed's GSN relative to the start's (1 at the start), +inf
        where some gait is not stable (J >= 1: its GSN is unbounded).

        Parameters
        ----------
        cand
            The candidate.

        Returns
        -------
        float
            Its objective (+inf for a candidate without orbits).
        """
        if self.objective_name == "spectral" or cand.objective >= 1.0:
            return cand.objective if self.objective_name == "spectral" else math.inf
        return max(g[d] / g0[d] for g, g0 in zip(cand.gsn, self.start.gsn, strict=True) for d in g)

    def nearest(self, y: np.ndarray) -> Candidate:
        """The archived candidate nearest ``y`` (Euclidean distance in the scaled coordinates).

        Parameters
        ----------
        y
            Scaled coordinates, shape (n,).

        Returns
        -------
        Candidate
            The nearest candidate with orbits.
        """
        return min(self.archive, key=lambda item: float(np.sum((item[0] - y) ** 2)))[1]

    def evaluate(self, y: np.ndarray) -> Candidate:
        """The candidate at ``y``, its orbits continued from the nearest archived one; archived
        if it has orbits, counted and logged either way.

        Parameters
        ----------
        y
            Scaled coordinates, shape (n,).

        Returns
        -------
        Candidate
            The candidate; without points and with ``failure`` set where an orbit was not found.
        """
        gains = self.space.gains(y)
        near = self.nearest(y)
        try:
            points = tuple(continue_point(self.model, p, near.gains, gains) for p in near.points)
            cand = self._with_gsn(Candidate(gains, points))
            self.archive.append((self.space.y(gains), cand))
        except NoOrbitError as exc:
            cand = Candidate(gains, failure=str(exc))
        self.evaluations += 1
        if self.log is not None:
            self.log(self.evaluations, cand)
        return cand

    def excess_friction(self, cand: Candidate) -> float:
        """How far the candidate's required friction exceeds :meth:`friction_cap`, summed over
        the speeds (0 where it stays within, and for a candidate without orbits, which
        scores +inf).

        Parameters
        ----------
        cand
            The candidate.

        Returns
        -------
        float
            The summed excess (>= 0).
        """
        if not cand.points:
            return 0.0
        return sum(
            max(0.0, (p.required_friction or 0.0) - self.friction_cap(q))
            for p, q in zip(cand.points, self.start.points, strict=True)
        )

    @staticmethod
    def friction_cap(start: SpeedPoint) -> float:
        """The required friction allowed at a speed: the MJCF's coefficient, or the start's
        where that needs more (a stance the start already verified on MuJoCo).

        Parameters
        ----------
        start
            The start's orbit at the speed.

        Returns
        -------
        float
            The friction cap.
        """
        return max(mjcf_friction(), start.required_friction or 0.0)

    def score(self, cand: Candidate) -> float:
        """What the optimiser minimises: J plus the excess friction (an exact penalty: a
        no-slip stance that MuJoCo's friction cannot hold slips there, and the reference
        model's multipliers stop describing it).

        Parameters
        ----------
        cand
            The candidate.

        Returns
        -------
        float
            :meth:`value` plus :meth:`excess_friction`.
        """
        return self.value(cand) + self.excess_friction(cand)

    def objective(self, y: np.ndarray) -> float:
        """The score of the candidate at ``y``: the function Nelder-Mead minimises.

        Parameters
        ----------
        y
            Scaled coordinates, shape (n,).

        Returns
        -------
        float
            :meth:`score` of :meth:`evaluate` at ``y``.
        """
        return self.score(self.evaluate(y))

    def best(self) -> Candidate:
        """The archived candidate of the lowest :meth:`score`.

        Returns
        -------
        Candidate
            The best candidate so far (the start before any evaluation).
        """
        return min((c for _, c in self.archive), key=self.score)


def optimise(designer: Designer, max_evals: int, step: float = 0.1, restarts: int = 3) -> Candidate:
    """Nelder-Mead from the start, restarted from the best point with a fresh simplex (edge
    ``step`` in y, pointing inwards at a bound) while a restart improves J by 1e-4 or more.

    Parameters
    ----------
    designer
        The objective and its archive (evaluations are counted there).
    max_evals
        The most evaluations in all, the start's included in the designer's count.
    step
        The simplex edge in the scaled coordinates y.
    restarts
        The most restarts after the first run.

    Returns
    -------
    Candidate
        The best candidate found (:meth:`Designer.best`).
    """
    y = designer.space.y(designer.start.gains)
    best = designer.score(designer.start)
    n = len(y)
    for _ in range(restarts + 1):
        left = max_evals - designer.evaluations
        if left <= n + 1:
            break
        simplex = np.vstack([y] + [y + _inward(y[i], step) * np.eye(n)[i] for i in range(n)])
        minimize(
            designer.objective,
            y,
            method="Nelder-Mead",
            bounds=[(0.0, 1.0)] * n,
            options={"initial_simplex": simplex, "maxfev": left, "xatol": 1e-3, "fatol": 1e-4},
        )
        cand = designer.best()
        if designer.score(cand) > best - 1e-4:
            break
        best, y = designer.score(cand), designer.space.y(cand.gains)
    return designer.best()


def _inward(yi: float, step: float) -> float:
    return step if yi + step <= 1.0 else -step


# ------------------------------------------------------------------ what pins the optimum
def mode_of(point: SpeedPoint, mu: complex) -> dict[str, float]:
    """The eigenvector of DP (on every coordinate but x_A) at ``mu``, as |component| per state
    coordinate, scaled to the largest 1 (angles in rad, rates in rad/s, K_v in m).

    Parameters
    ----------
    point
        The orbit whose DP is read.
    mu
        The multiplier; the eigenvalue nearest it is taken.

    Returns
    -------
    dict of str to float
        |component| per name of :data:`STATE_NAMES` (x_A left out), the largest 1.
    """
    idx = list(ANALYSED_COORDS)
    w, v = scipy.linalg.eig(point.mono.DP[np.ix_(idx, idx)])
    vec = np.abs(v[:, int(np.argmin(np.abs(w - mu)))])
    vec /= vec.max()
    return {STATE_NAMES[j]: float(c) for j, c in zip(idx, vec, strict=True)}


def sensitivities(
    model: str, point: SpeedPoint, gains: Gains, mu: complex, rel_step: float = 1e-3
) -> dict[str, float]:
    """d|mu| / d ln g for each gain g: central differences of the orbit continued to
    g (1 +- rel_step), the multiplier followed as the one nearest ``mu``. The step: J's
    sensitivities are O(0.1) and the saltation |mu| is accurate to ~1e-9, so 1e-3 leaves a
    noise of ~1e-6 against a truncation of O(rel_step^2).

    Parameters
    ----------
    model
        ``reference`` or ``mujoco``.
    point
        The orbit at ``gains``.
    gains
        The gain set the derivatives are taken at.
    mu
        The multiplier followed.
    rel_step
        The relative step of each gain.

    Returns
    -------
    dict of str to float
        d|mu| / d ln g per gain name of :data:`mjhop.params.GAIN_NAMES`.

    Raises
    ------
    NoOrbitError
        If the orbit cannot be continued to a moved gain.
    """
    out = {}
    for name in GAIN_NAMES:
        g = getattr(gains, name)
        h = rel_step * g
        moduli = []
        for sign in (1.0, -1.0):
            moved = continue_point(model, point, gains, gains.with_(**{name: g + sign * h}))
            near = min((m.mu for m in moved.floquet.multipliers), key=lambda m: abs(m - mu))
            moduli.append(abs(near))
        out[name] = (moduli[0] - moduli[1]) / (2 * rel_step)
    return out


# ------------------------------------------------------------------ verification on MuJoCo
@dataclass(frozen=True)
class Verified:
    """One speed on both models: worst nontrivial |mu| and the controlled and internal ones.

    Attributes
    ----------
    v_d
        The target speed (m/s).
    reference
        The orbit on the reference model.
    mujoco
        The orbit on MuJoCo (None if none was found).
    failure
        Why MuJoCo has no orbit ("" if it has one).
    """

    v_d: float
    reference: SpeedPoint
    mujoco: SpeedPoint | None
    failure: str = ""

    def as_dict(self) -> dict[str, float | str | None]:
        """The row of the ``design`` table.

        Returns
        -------
        dict
            ``v_d``; worst, controlled and internal |mu| per model (``reference_*``,
            ``mujoco_*``; None without a MuJoCo orbit); ``worst_diff``, the difference of the
            two worst ones; ``failure`` (None if none).
        """

        def row(p: SpeedPoint | None, key: str) -> dict[str, float | None]:
            if p is None:
                return {f"{key}_worst": None, f"{key}_controlled": None, f"{key}_internal": None}
            return {f"{key}_worst": p.worst, f"{key}_controlled": p.abs_of("controlled"),
                    f"{key}_internal": p.abs_of("internal")}  # fmt: skip

        diff = None if self.mujoco is None else abs(self.mujoco.worst - self.reference.worst)
        return {"v_d": self.v_d, **row(self.reference, "reference"),
                **row(self.mujoco, "mujoco"), "worst_diff": diff,
                "failure": self.failure or None}  # fmt: skip


def verify_candidate(candidate: Candidate, workers: Workers = None) -> list[Verified]:
    """The candidate on MuJoCo at every speed: Newton shooting on the FD map from the reference
    orbit (MuJoCo's soft contact lands it within ~1e-4), its FD monodromy and multipliers.

    Parameters
    ----------
    candidate
        The candidate, with its reference orbits.
    workers
        Processes for Newton's and the monodromy's finite differences (None: this process).

    Returns
    -------
    list of Verified
        One row per speed, in the order of ``candidate.points``.
    """
    rows = []
    for ref in candidate.points:
        pmap = build_map("mujoco", _setting(ref.v_d, candidate.gains))
        try:
            orbit = periodic_orbit(pmap, ref.x_hat, workers=workers)
        except NoOrbitError as exc:
            rows.append(Verified(ref.v_d, ref, None, str(exc)))
            continue
        mono = linearize(pmap, orbit.x_hat, "fd", workers)[2]
        rows.append(Verified(ref.v_d, ref, SpeedPoint(ref.v_d, orbit.x_hat, mono, analyse(mono))))
    return rows


# ------------------------------------------------------------------ the design run
@dataclass(frozen=True)
class Pin:
    """The multiplier that sets J at the design: speed, label, mu, its mode and its
    sensitivities d|mu| / d ln g to every gain.

    Attributes
    ----------
    v_d
        The speed where J is set (m/s).
    label
        The multiplier's label, ``controlled`` or ``internal``.
    mu
        The multiplier.
    mode
        Its eigenvector, :func:`mode_of`.
    sensitivities
        d|mu| / d ln g per gain, :func:`sensitivities`.
    """

    v_d: float
    label: str
    mu: complex
    mode: dict[str, float]
    sensitivities: dict[str, float]

    def as_dict(self) -> dict[str, object]:
        """The pin as JSON-ready values.

        Returns
        -------
        dict
            ``v_d``, ``label``, ``re``, ``im`` and ``abs`` of mu, ``mode``, ``sensitivities``.
        """
        return {"v_d": self.v_d, "label": self.label, "re": self.mu.real, "im": self.mu.imag,
                "abs": abs(self.mu), "mode": self.mode,
                "sensitivities": self.sensitivities}  # fmt: skip


def pin(model: str, cand: Candidate) -> Pin:
    """What sets J at ``cand``: the worst nontrivial multiplier over the speeds.

    Parameters
    ----------
    model
        ``reference`` or ``mujoco``, for the sensitivities.
    cand
        The candidate, with its orbits.

    Returns
    -------
    Pin
        The multiplier, its speed, mode and sensitivities.
    """
    point = max(cand.points, key=lambda p: p.worst)
    m = max(
        (m for m in point.floquet.multipliers if m.label in NONTRIVIAL), key=lambda m: abs(m.mu)
    )
    return Pin(point.v_d, m.label, m.mu, mode_of(point, m.mu),
               sensitivities(model, point, cand.gains, m.mu))  # fmt: skip
