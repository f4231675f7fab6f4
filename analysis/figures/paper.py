"""Figures of the analyser: the paper's Fig. 3, the stability diagram and the
convergence plot, all in one style.

* :func:`fig3`: forward hopping (A), hopping on the spot (B) and backward hopping (C), five hops
  each from the MuJoCo simulator started on the periodic gait: the path of the centre of mass
  G (blue) and of the tiptoe A (red), and stroboscopic stick figures of the leg (foot, shank,
  thigh, reaction wheel), one per period at increasing phase shifts, with equal scales on both
  axes. The plotted data are returned (:class:`Fig3Data`), so they can be checked against a
  direct simulation. ``reference=True`` overlays the reference (rigid-contact) model's paths
  from the same start, dashed.
* :func:`stability_diagram`: |mu| of the internal and the controlled Floquet multipliers versus
  v_d per model, the unit-circle line |mu| = 1 and the stable speed band shaded; below, the
  period and the tiptoe apex.
* :func:`convergence_plot`: the largest difference of the nontrivial multipliers versus the
  contact stiffness (log axes), and the wall time of each rung.

Command line: ``mjhop-analyse figure fig3 [--out FILE.png]`` (:mod:`mjhop.analysis.cli.figure`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from mjhop.gait import gait_start
from mjhop.kinematics import Kinematics
from mjhop.params import CASES, N_Q, get_case, load_model
from mjhop.pictures.style import check_plot_path, house_style, pyplot, save_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
from mjhop.sim import Event, Sampler, SimulationError, Simulator, stepping

#: Image formats the figure functions write.
#: Colours: the paper's blue CoM path and red tiptoe path; one colour per model elsewhere.
COM_COLOUR = "tab:blue"
TOE_COLOUR = "tab:red"
MODEL_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")
STICK_COLOUR = "0.15"
WHEEL_GEOM = "wheel"
#: Sampling interval (s) of the recorded paths; events are sampled too.
SAMPLE_DT = 1e-3


class FigureError(ValueError):
    """Bad input for a figure (case, path, extension, rows): reported in one line."""


# ------------------------------------------------------------------------------ style
def check_figure_path(out: str | Path) -> Path:
    """``out`` if its extension is a supported image format and its folder is writable.

    Parameters
    ----------
    out
        The image file (.png, .pdf, .svg).

    Returns
    -------
    Path
        ``out`` as a Path.

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written.
    """
    return check_plot_path(out, FigureError)


# ------------------------------------------------------------------------------ Fig. 3 data
@dataclass
class CasePaths:
    """What Fig. 3 plots for one case, in the simulator's world coordinates (m, s).

    Attributes
    ----------
    case
        The paper's case, ``A``, ``B`` or ``C``.
    v_d
        Its target speed (m/s).
    start
        How the start lift-off state was obtained (:func:`mjhop.gait.gait_start`).
    x_hat0
        The start lift-off state x_hat = [q, qdot, K_v], shape (13,).
    t
        Sample times from the start lift-off, shape (N,).
    qpos
        The simulator's q there, shape (N, 6).
    com
        x_G, z_G (``data.subtree_com`` of the root body), shape (N, 2).
    toe
        x_A, z_A (site A), shape (N, 2).
    points
        The sites A, B, C, D (tiptoe, ankle, knee, hip), shape (N, 4, 2).
    wheel_angle
        The wheel's absolute angle th1 + th12 + th23 + th_r (rad), shape (N,).
    liftoffs
        Times of the lift-offs ending each hop.
    touchdowns
        Times of the touchdowns.
    strobe
        Sample indices of the stick figures, one per hop.
    x_shift
        Subtracted from x in the picture (x_G = 0 at the start).
    reference
        The reference model's paths from the same start (``t``, ``qpos``, ``com``, ``toe``,
        :func:`reference_paths`), or None.
    """

    case: str
    v_d: float
    start: str
    x_hat0: np.ndarray
    t: np.ndarray
    qpos: np.ndarray
    com: np.ndarray
    toe: np.ndarray
    points: np.ndarray
    wheel_angle: np.ndarray
    liftoffs: np.ndarray
    touchdowns: np.ndarray
    strobe: np.ndarray
    x_shift: float
    reference: dict[str, np.ndarray] | None = None


@dataclass
class Fig3Data:
    """The figure file and the per-case data it shows.

    Attributes
    ----------
    out
        The figure file (None: not written).
    hops
        Hops per case.
    cases
        Per case name, its :class:`CasePaths`, in the order drawn.
    """

    out: Path | None
    hops: int
    cases: dict[str, CasePaths] = field(default_factory=dict)


def record_hops(
    sim: Simulator, hops: int, sample_dt: float = SAMPLE_DT
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Step ``hops`` strides from the simulator's current state; sample q every ``sample_dt``
    and at every touchdown and lift-off.

    The samples are a :class:`~mjhop.sim.Sampler`'s (none lies past a lift-off), with the
    event states added.

    Parameters
    ----------
    sim
        The simulator, at the start; left at the last lift-off.
    hops
        Strides to step (each ends at a lift-off).
    sample_dt
        The sampling interval (s).

    Returns
    -------
    t : numpy.ndarray
        Sample times (s) relative to the start, shape (N,).
    qpos : numpy.ndarray
        The simulator's q at them, shape (N, nq).
    liftoffs : numpy.ndarray
        Lift-off times (s) relative to the start, shape (hops,).
    touchdowns : numpy.ndarray
        Touchdown times (s) relative to the start.

    Raises
    ------
    SimulationError
        If the hopper falls.
    """
    t0, nq = sim.time, sim.model.nq
    sampler = Sampler(sim, 1.0 / sample_dt, t0=t0)  # the step nearest to each grid time
    times, qs = [np.empty(0)], [np.empty((0, nq))]
    liftoffs: list[float] = []
    touchdowns: list[float] = []
    for stop in stepping(sim, math.inf, sampler):
        times.append(stop.rows[:, 0] - t0)
        qs.append(stop.rows[:, 1 : 1 + nq])
        t = sim.time - t0
        if stop.event is Event.FALL:
            fall = sim.fall
            raise SimulationError(f"the hopper fell: {fall.reason if fall else 'unknown'}")
        if stop.event in (Event.TOUCHDOWN, Event.LIFTOFF):
            (liftoffs if stop.event is Event.LIFTOFF else touchdowns).append(t)
            if not len(times[-1]) or times[-1][-1] < t:  # the event state, if not sampled
                times.append(np.array([t]))
                qs.append(sim.data.qpos[None, :].copy())
        if len(liftoffs) == hops:
            break
    return np.concatenate(times), np.concatenate(qs), np.array(liftoffs), np.array(touchdowns)


def strobe_indices(t: np.ndarray, liftoffs: np.ndarray, phases: Sequence[float]) -> np.ndarray:
    """One sample per period: in hop k (from lift-off k-1 to lift-off k) the sample nearest to
    the phase ``phases[k]`` of that period.

    Parameters
    ----------
    t
        Sample times (s) from the start lift-off, shape (N,).
    liftoffs
        The lift-off times (s) ending each hop.
    phases
        The phase per period, as a fraction of it (used cyclically if shorter).

    Returns
    -------
    numpy.ndarray
        Sample indices into ``t``, one per hop (int).
    """
    starts = np.concatenate([[0.0], liftoffs[:-1]])
    idx = []
    for k, (a, b) in enumerate(zip(starts, liftoffs)):
        target = a + phases[k % len(phases)] * (b - a)
        idx.append(int(np.argmin(np.abs(t - target))))
    return np.array(idx, dtype=int)


def case_paths(
    case: str,
    hops: int = 5,
    *,
    settle_hops: int | None = None,
    phases: Sequence[float] | None = None,
    sample_dt: float = SAMPLE_DT,
    reference: bool = False,
) -> CasePaths:
    """Simulate one case of Fig. 3 on its periodic gait and collect what the figure shows.

    Parameters
    ----------
    case
        The paper's case, ``A``, ``B`` or ``C``.
    hops
        Hops to record.
    settle_hops
        Hops from the standing drop to settle on the gait instead of starting from the gait
        table (None: :func:`mjhop.gait.gait_start`'s default).
    phases
        The stick-figure phase per period (None: k/hops in hop k).
    sample_dt
        The sampling interval (s).
    reference
        Also the reference model's paths from the same start.

    Returns
    -------
    CasePaths
        The paths, events and stick-figure samples.

    Raises
    ------
    SimulationError
        If the hopper falls.
    FigureError
        If a stride of the reference model fails (with ``reference``).
    """
    c = get_case(case)
    sim = Simulator(v_d=c.v_d)
    x_hat0, how = gait_start(sim, settle_hops, case)
    t, qpos, liftoffs, touchdowns = record_hops(sim, hops, sample_dt)
    com, points = Kinematics(sim.model).paths(qpos)
    if phases is None:
        phases = [k / hops for k in range(hops)]
    strobe = strobe_indices(t, liftoffs, phases)
    paths = CasePaths(
        case=case,
        v_d=c.v_d,
        start=how,
        x_hat0=x_hat0,
        t=t,
        qpos=qpos,
        com=com,
        toe=points[:, 0, :].copy(),
        points=points,
        wheel_angle=qpos[:, 2:6].sum(axis=1),
        liftoffs=liftoffs,
        touchdowns=touchdowns,
        strobe=strobe,
        x_shift=float(com[0, 0]),
    )
    if reference:
        paths.reference = reference_paths(sim, x_hat0, hops, sample_dt)
    return paths


def reference_paths(
    sim: Simulator, x_hat0: np.ndarray, hops: int, sample_dt: float = SAMPLE_DT
) -> dict[str, np.ndarray]:
    """The reference (rigid-contact) model's CoM and tiptoe paths for ``hops`` strides from
    ``x_hat0``, the soft-contact lift-off state with the tiptoe put on the ground at rest
    (z_A = xdot_A = zdot_A = 0: a rigid lift-off). Sampled every ``sample_dt`` on the
    integrator's dense output; the positions come from the same MJCF kinematics.

    Parameters
    ----------
    sim
        The simulator whose parameters, gains, v_d and MJCF kinematics are used.
    x_hat0
        The soft-contact lift-off state, shape (13,).
    hops
        Strides to integrate.
    sample_dt
        The sampling interval (s).

    Returns
    -------
    dict of str to numpy.ndarray
        ``t`` (N,) times from the start (s), ``qpos`` (N, 6), ``com`` (N, 2) and ``toe``
        (N, 2) as in :class:`CasePaths`.

    Raises
    ------
    FigureError
        If a stride of the reference model fails.
    """
    from mjhop.analysis.maps.poincare import StrideError
    from mjhop.analysis.maps.reference.hybrid import stride
    from mjhop.analysis.maps.reference.model import ReferenceMap

    model = ReferenceMap(sim.params, sim.gains, sim.v_d)
    x = np.array(x_hat0, dtype=float)
    x[1] = x[6] = x[7] = 0.0
    t_all, q_all = [np.zeros(1)], [x[None, :N_Q]]
    t0 = 0.0
    for k in range(hops):
        try:
            rec = stride(model.fields, x, model.tol, dense=True)
        except StrideError as exc:
            raise FigureError(f"reference model, stride {k + 1} at v_d={sim.v_d}: {exc}") from None
        for phase in (rec.flight, rec.stance):
            assert phase.dense is not None
            ts = np.append(np.arange(sample_dt, phase.duration, sample_dt), phase.duration)
            t_all.append(t0 + ts)
            q_all.append(np.asarray(phase.dense(ts)).T[:, :N_Q])
            t0 += phase.duration
        x = rec.x_next
    t = np.concatenate(t_all)
    qpos = np.concatenate(q_all)
    com, points = Kinematics(sim.model).paths(qpos)
    return {"t": t, "qpos": qpos, "com": com, "toe": points[:, 0, :].copy()}


# ------------------------------------------------------------------------------ Fig. 3 plot
def _wheel_radius(model: mujoco.MjModel) -> float:
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, WHEEL_GEOM)
    return float(model.geom_size[g, 0]) if g >= 0 else 0.15


def draw_stick(
    ax: Axes, points: np.ndarray, wheel_angle: float, radius: float, alpha: float = 1.0
) -> None:
    """The leg at one instant: foot A-B, shank B-C, thigh C-D, the wheel at D with a spoke.

    Parameters
    ----------
    ax
        The axes to draw on.
    points
        The sites A, B, C, D in the picture's coordinates (m), shape (4, 2).
    wheel_angle
        The wheel's absolute angle (rad), for the spoke.
    radius
        The wheel's radius (m).
    alpha
        The opacity, 0 to 1.
    """
    ax.plot(points[:, 0], points[:, 1], "-", color=STICK_COLOUR, lw=1.6, alpha=alpha, zorder=3)
    ax.plot(points[1:, 0], points[1:, 1], "o", ms=2.8, mfc="white", mec=STICK_COLOUR,
            mew=0.8, alpha=alpha, zorder=4)  # fmt: skip
    D = points[3]
    from matplotlib.patches import Circle

    ax.add_patch(Circle((D[0], D[1]), radius, fc="0.85", ec=STICK_COLOUR, lw=0.9,
                        alpha=0.55 * alpha, zorder=2))  # fmt: skip
    tip = D + radius * np.array([math.cos(wheel_angle), math.sin(wheel_angle)])
    ax.plot([D[0], tip[0]], [D[1], tip[1]], "-", color=STICK_COLOUR, lw=1.0, alpha=alpha, zorder=3)


def plot_fig3(data: Fig3Data, radius: float, out: Path | None) -> Figure:
    """Draw the panels of :class:`Fig3Data` side by side with equal, shared scales.

    Parameters
    ----------
    data
        The cases to draw.
    radius
        The wheel's radius (m).
    out
        The image file (None: not written).

    Returns
    -------
    Figure
        The matplotlib figure.
    """
    names = list(data.cases)
    spans = []
    for p in data.cases.values():
        x = np.concatenate([p.points[:, :, 0].ravel(), p.com[:, 0]]) - p.x_shift
        spans.append((x.min() - radius, x.max() + radius))
    width = max(b - a for a, b in spans) + 0.1
    z_top = max(float(p.points[:, :, 1].max()) for p in data.cases.values()) + radius + 0.05
    plt = pyplot()
    with house_style():
        fig, axes = plt.subplots(1, len(names), figsize=(3.4 * len(names), 4.2), squeeze=False)
        for ax, name, (a, b) in zip(axes[0], names, spans):
            p = data.cases[name]
            dx = p.x_shift
            mid = 0.5 * (a + b)
            ax.axhspan(-0.06, 0.0, color="0.88", zorder=0)
            ax.axhline(0.0, color="0.4", lw=0.8, zorder=1)
            for j, i in enumerate(p.strobe):
                draw_stick(ax, p.points[i] - [dx, 0.0], float(p.wheel_angle[i]), radius,
                           alpha=0.45 + 0.55 * (j + 1) / len(p.strobe))  # fmt: skip
            ax.plot(p.com[:, 0] - dx, p.com[:, 1], color=COM_COLOUR, lw=1.5, zorder=5,
                    label="CoM G (MuJoCo)")  # fmt: skip
            ax.plot(p.toe[:, 0] - dx, p.toe[:, 1], color=TOE_COLOUR, lw=1.5, zorder=5,
                    label="tiptoe A (MuJoCo)")  # fmt: skip
            if p.reference is not None:
                ref = p.reference
                ax.plot(ref["com"][:, 0] - dx, ref["com"][:, 1], "--", color="navy", lw=1.0,
                        zorder=6, label="CoM G (reference)")  # fmt: skip
                ax.plot(ref["toe"][:, 0] - dx, ref["toe"][:, 1], "--", color="darkred", lw=1.0,
                        zorder=6, label="tiptoe A (reference)")  # fmt: skip
            ax.set_xlim(mid - width / 2, mid + width / 2)
            ax.set_ylim(-0.06, z_top)
            ax.set_aspect("equal", adjustable="box")
            title = CASES[name].title if name in CASES else name
            ax.set_title(f"{name}: {title}, v_d = {p.v_d:+.1f} m/s", fontsize=9)
            ax.set_xlabel("x − x_G(0) [m]")
        axes[0][0].set_ylabel("z [m]")
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0),
                   ncol=len(labels), frameon=False)  # fmt: skip
        starts = {p.start for p in data.cases.values()}
        start = (
            starts.pop()
            if len(starts) == 1
            else "; ".join(f"{n}: {p.start}" for n, p in data.cases.items())
        )
        fig.text(0.5, -0.06, f"start: {start}", ha="center", va="top", fontsize=7, color="0.35")
        fig.suptitle(f"Fig. 3: {data.hops} hops on the periodic gait (MuJoCo), a stick figure "
                     f"once per period at phase shift k/{data.hops}", fontsize=10)  # fmt: skip
        fig.tight_layout()
        if out is not None:
            save_figure(fig, out)
    return fig


def fig3(
    out: str | Path | None,
    cases: str | Sequence[str] = "ABC",
    hops: int = 5,
    reference: bool = False,
    *,
    settle_hops: int | None = None,
    phases: Sequence[float] | None = None,
) -> Fig3Data:
    """The paper's Fig. 3: simulate each case and write the figure to ``out``.

    Parameters
    ----------
    out
        The image file (.png, .pdf, .svg); None: only compute.
    cases
        The cases to draw, e.g. ``"ABC"`` or ``["A", "C"]``.
    hops
        Hops per case.
    reference
        Overlay the reference (rigid-contact) model's paths from the same start, dashed.
    settle_hops
        Overrides the start: that many hops from the standing drop instead of the periodic
        gait of ``assets/orbits.json`` (or the default settling, see
        :func:`mjhop.gait.gait_start`).
    phases
        The stick-figure phase per period (default k/hops).

    Returns
    -------
    Fig3Data
        The plotted data (:class:`Fig3Data`).

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written, ``cases`` is empty
        or names an unknown case, ``hops`` is below 1, or a reference stride fails.
    SimulationError
        If the hopper falls.
    """
    path = check_figure_path(out) if out is not None else None
    names = list(cases)
    if not names:
        raise FigureError("no cases to plot")
    for name in names:
        if name not in CASES:
            raise FigureError(f"unknown case {name!r}; choose from {''.join(sorted(CASES))}")
    if hops < 1:
        raise FigureError(f"hops={hops} must be at least 1")
    data = Fig3Data(path, hops)
    for name in names:
        data.cases[name] = case_paths(
            name, hops, settle_hops=settle_hops, phases=phases, reference=reference
        )
    plot_fig3(data, _wheel_radius(load_model()), path)
    return data


# ------------------------------------------------------------------------------ sweep plots
def _col(rows: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    """A row field as floats (None and missing -> nan)."""
    out = []
    for r in rows:
        v = r.get(key)
        out.append(math.nan if v is None else float(v))
    return np.array(out, dtype=float)


def _ok(rows: Sequence[dict[str, Any]]) -> np.ndarray:
    return np.array([not r.get("error") for r in rows], dtype=bool)


def stable_bands(v: np.ndarray, stable: np.ndarray) -> list[tuple[float, float]]:
    """Contiguous runs of stable grid speeds, as (first, last) v_d of each run.

    Parameters
    ----------
    v
        The grid speeds v_d (m/s), in any order.
    stable
        Whether the gait at each is stable (bool, same shape as ``v``).

    Returns
    -------
    list of tuple of (float, float)
        The (first, last) v_d of each run, in increasing v_d.
    """
    order = np.argsort(v)
    v, stable = v[order], stable[order]
    bands: list[tuple[float, float]] = []
    start: float | None = None
    for i, s in enumerate(stable):
        if s and start is None:
            start = float(v[i])
        if start is not None and (not s or i == len(v) - 1):
            end = float(v[i] if s else v[i - 1])
            bands.append((start, end))
            start = None
    return bands


def stability_diagram(rows: dict[str, list[dict[str, Any]]], out: str | Path) -> dict[str, Any]:
    """|mu| (internal and controlled) vs v_d per model with the stable band; writes ``out``.

    Parameters
    ----------
    rows
        Per model, the sweep's rows: ``v_d``, ``period``, ``toe_apex``, ``max_internal_abs``,
        ``controlled_abs``, ``internal_stable``, ``orbit_stable``, ``error``.
    out
        The image file (.png, .pdf, .svg).

    Returns
    -------
    dict
        What was plotted: per model the arrays (``v_d``, ``internal``, ``controlled``,
        ``stable``, ``ok``) and the stable ``bands``.

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written, or there are no
        rows.
    """
    path = check_figure_path(out)
    if not rows or not any(rows.values()):
        raise FigureError("no sweep rows to plot")
    plotted: dict[str, Any] = {}
    plt = pyplot()
    with house_style():
        fig, (ax, ax2) = plt.subplots(
            2, 1, figsize=(8.6, 5.6), sharex=True, gridspec_kw={"height_ratios": [2, 1.2]}
        )
        ax.axhline(1.0, color="k", lw=0.9, ls=":", label="|μ| = 1 (unit circle)")
        ax3 = ax2.twinx()
        ax3.spines["right"].set_visible(True)
        for k, (model, mrows) in enumerate(rows.items()):
            rows_sorted = sorted(mrows, key=lambda r: float(r["v_d"]))
            colour = MODEL_COLOURS[k % len(MODEL_COLOURS)]
            v = _col(rows_sorted, "v_d")
            ok = _ok(rows_sorted)
            internal = _col(rows_sorted, "max_internal_abs")
            controlled = _col(rows_sorted, "controlled_abs")
            stable = ok & np.array([bool(r.get("orbit_stable")) for r in rows_sorted])
            bands = stable_bands(v, stable)
            for j, (a, b) in enumerate(bands):
                pad = 0.004 * max(1e-9, float(np.ptp(v)))
                ax.axvspan(a - pad, b + pad, color=colour, alpha=0.10, lw=0,
                           label=f"{model}: stable band" if j == 0 else None)  # fmt: skip
            # later models thinner and with smaller marks, so that coinciding curves stay visible
            lw, ms = max(0.8, 2.0 - 0.6 * k), max(2.0, 4.5 - 1.2 * k)
            ax.plot(v[ok], internal[ok], "o-", color=colour, ms=ms, lw=lw,
                    label=f"{model}: max |μ| internal")  # fmt: skip
            ax.plot(v[ok], controlled[ok], "s--", color=colour, ms=ms, lw=lw, mfc="white",
                    label=f"{model}: |μ| controlled")  # fmt: skip
            if (~ok).any():  # along the bottom edge, whatever the |mu| range
                y = np.full((~ok).sum(), 0.03 + 0.04 * k)
                ax.plot(v[~ok], y, "x", color=colour, ms=6, transform=ax.get_xaxis_transform(),
                        label=f"{model}: no orbit")  # fmt: skip
            ax2.plot(v[ok], _col(rows_sorted, "period")[ok], "o-", color=colour, ms=ms, lw=lw)
            ax3.plot(v[ok], 1e3 * _col(rows_sorted, "toe_apex")[ok], "^:", color=colour, ms=ms,
                     lw=lw)  # fmt: skip
            plotted[model] = {"v_d": v, "internal": internal, "controlled": controlled,
                              "stable": stable, "bands": bands, "ok": ok}  # fmt: skip
        ax.set_ylabel("|μ|")
        values = np.concatenate([np.r_[d["internal"], d["controlled"]] for d in plotted.values()])
        values = values[np.isfinite(values)]
        lo = min(float(values.min()) if values.size else 0.0, 1.0)
        hi = max(float(values.max()) if values.size else 1.0, 1.0)
        pad = 0.08 * max(hi - lo, 0.1)
        ax.set_ylim(max(0.0, lo - 2 * pad), hi + pad)
        ax.set_title("Stability of the periodic gait vs target speed")
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
        ax2.set_xlabel("v_d [m/s]")
        ax2.set_ylabel("period T [s] (o)")
        ax3.set_ylabel("tiptoe apex [mm] (^)")
        ax3.grid(False)
        fig.tight_layout()
        save_figure(fig, path)
    return plotted


def convergence_plot(rows: Sequence[dict[str, Any]], out: str | Path) -> dict[str, Any]:
    """max |mu - mu_ref| of the nontrivial multipliers vs contact stiffness; writes ``out``.

    Parameters
    ----------
    rows
        The converge rows: ``rung``, ``stiffness`` (None for the ideal/reference rungs,
        drawn as horizontal lines), ``dt``, ``radius``, ``max_nontrivial_diff``, ``wall``.
    out
        The image file (.png, .pdf, .svg).

    Returns
    -------
    dict
        What was plotted: the soft rungs' ``stiffness``, ``diff`` and ``wall`` arrays and the
        ``rigid`` rows.

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written, or there are no
        rows.
    """
    path = check_figure_path(out)
    if not rows:
        raise FigureError("no convergence rows to plot")
    soft = sorted(
        (r for r in rows if r.get("stiffness") is not None), key=lambda r: float(r["stiffness"])
    )
    rigid = [r for r in rows if r.get("stiffness") is None]
    k = _col(soft, "stiffness")
    diff = _col(soft, "max_nontrivial_diff")
    wall = _col(soft, "wall")
    good = np.isfinite(diff) & (diff > 0) & np.isfinite(k) & (k > 0)
    plt = pyplot()
    with house_style():
        fig, (ax, ax2) = plt.subplots(
            1, 2, figsize=(9.0, 3.8), gridspec_kw={"width_ratios": [3, 2]}
        )
        ax.loglog(k[good], diff[good], "o-", color=MODEL_COLOURS[0], ms=4,
                  label="soft contact (MuJoCo)")  # fmt: skip
        for r, kk, dd in zip(soft, k, diff):
            if np.isfinite(dd) and dd > 0:
                ax.annotate(f"dt={float(r['dt']):.0e}", (kk, dd), textcoords="offset points",
                            xytext=(4, 4), fontsize=7)  # fmt: skip
        for j, r in enumerate(rigid):
            d = r.get("max_nontrivial_diff")
            if d is not None and math.isfinite(float(d)) and float(d) > 0:
                ax.axhline(float(d), color=MODEL_COLOURS[(j + 1) % len(MODEL_COLOURS)], ls="--",
                           lw=1.0, label=f"{r['rung']} (rigid)")  # fmt: skip
        ax.set_xlabel("contact stiffness (direct solref)")
        ax.set_ylabel("max |Δμ| nontrivial")
        ax.set_title("Multipliers vs the reference model")
        if good.any() or rigid:
            ax.legend(loc="best")
        labels = [str(r["rung"]) for r in soft] + [str(r["rung"]) for r in rigid]
        walls = list(wall) + list(_col(rigid, "wall"))
        ax2.bar(range(len(labels)), walls, color=MODEL_COLOURS[0], alpha=0.7)
        ax2.set_xticks(range(len(labels)), labels, rotation=45, ha="right", fontsize=7)
        ax2.set_ylabel("wall time [s]")
        ax2.set_title("Cost per rung")
        fig.tight_layout()
        save_figure(fig, path)
    return {"stiffness": k, "diff": diff, "wall": wall, "rigid": rigid}
