"""Time series of a logged run: ``mjhop plot FILE.mcap``.

From a run log (:func:`mjhop.runlog.read_run`), one figure with a shared time axis:

1. the CoM height z_G (computed from the logged q with the log's own MJCF);
2. the tiptoe height z_A;
3. the horizontal CoM speed xdot_G with the target v_d and the mean speed of each stride;
4. K_v and sigma (eqs. 18, 22) per stride, at the lift-offs;
5. the torques M_B, M_C, M_D.

Stance phases (phase = 1 in ``/hopper/state``) are shaded in every panel.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mjhop.kinematics import Kinematics
from mjhop.messages import first_line
from mjhop.params import load_model
from mjhop.pictures import style as plotstyle
from mjhop.pictures.style import house_style, pyplot, save_figure

STANCE_COLOUR = "0.85"


class PlotError(ValueError):
    """Bad input for ``mjhop plot``: reported in one line by the CLI."""


def check_plot_path(out: str | Path) -> Path:
    """``out`` if it can be written as a figure (:func:`mjhop.pictures.style.check_plot_path`).

    Parameters
    ----------
    out
        The figure's path.

    Returns
    -------
    pathlib.Path
        ``out`` as a Path.

    Raises
    ------
    PlotError
        Its extension is not a figure format, or its folder is missing or not writable.
    """
    return plotstyle.check_plot_path(out, PlotError)


def read_log(path: Path, allow_incomplete: bool = False) -> Any:
    """:func:`mjhop.runlog.read_run`, with any failure of a damaged file as one
    :class:`ValueError` line naming the file.

    Parameters
    ----------
    path
        The run log (``.mcap``).
    allow_incomplete
        Return what is readable of a truncated or aborted log instead of raising.

    Returns
    -------
    mjhop.runlog.RunLog
        The log.

    Raises
    ------
    PlotError
        The file does not exist, or reading it failed otherwise than with a LogError.
    mjhop.runlog.LogError
        The reader's own error: not a readable (or, without ``allow_incomplete``, complete)
        run log.
    """
    from mjhop.runlog import LogError, read_run

    if not path.is_file():
        raise PlotError(f"log file not found: {path}")
    try:
        return read_run(path, allow_incomplete=allow_incomplete)
    except LogError:
        raise
    except Exception as exc:  # noqa: BLE001 - a damaged file can fail the reader anywhere
        detail = first_line(exc, typed=True)
        raise PlotError(f"cannot read {path} as an mjhop run log ({detail})") from None


def stance_intervals(t: np.ndarray, phase: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times of the runs of samples with phase == 1 (stance).

    Parameters
    ----------
    t
        The sample times (s), shape (N,).
    phase
        The phase of each sample (0 flight, 1 stance), shape (N,).

    Returns
    -------
    list[tuple[float, float]]
        One (start, end) per stance run (s); a start is the sample before the run's first
        (the touchdown lies between the two), except at the first sample.
    """
    stance = np.asarray(phase).astype(int) == 1
    out: list[tuple[float, float]] = []
    i, n = 0, len(stance)
    while i < n:
        if stance[i]:
            j = i
            while j + 1 < n and stance[j + 1]:
                j += 1
            a = t[i - 1] if i > 0 else t[i]  # the touchdown lies between the two samples
            out.append((float(a), float(t[j])))
            i = j + 1
        else:
            i += 1
    return out


def com_height(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """z_G for each row of qpos (the root body's ``subtree_com``).

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    qpos
        The configurations q, shape (N, 6).

    Returns
    -------
    numpy.ndarray
        z_G of each row (m), shape (N,).
    """
    return Kinematics(model).paths(qpos)[0][:, 1]


def run_series(log: Any) -> dict[str, Any]:
    """The arrays the plot shows, from a :class:`mjhop.runlog.RunLog`.

    Parameters
    ----------
    log
        The run log (its ``/hopper/state`` and ``/hopper/stride`` channels, run settings and
        MJCF).

    Returns
    -------
    dict[str, Any]
        The state series (``t``, ``z_G``, ``z_A``, ``xdot_G``, ``torques``, ``phase``), the
        ``stance`` intervals, the per-stride series (``stride_t``, ``stride_period``,
        ``stride_speed``, ``K_v``, ``sigma``), and ``v_d``, ``case``, ``complete``.

    Raises
    ------
    PlotError
        The log has no ``/hopper/state`` samples, or lacks fields the plot needs.
    mjhop.params.ModelError
        The log's MJCF does not compile or fails the model's checks.
    """
    state = log.channels.get("/hopper/state", {})
    needed = ("time", "q", "phase", "torques", "xdot_G")
    missing = [k for k in needed if k not in state]
    if missing or len(state.get("time", ())) == 0:
        raise PlotError(f"{log.path} has no /hopper/state samples to plot (missing {missing})")
    model = load_model(log.mjcf, log.path.name)
    t = np.asarray(state["time"], dtype=float)
    q = np.asarray(state["q"], dtype=float)
    strides = log.channels.get("/hopper/stride", {})
    v_d = log.run.get("v_d")
    return {
        "t": t,
        "z_G": com_height(model, q),
        "z_A": q[:, 1],
        "xdot_G": np.asarray(state["xdot_G"], dtype=float),
        "torques": np.asarray(state["torques"], dtype=float).reshape(len(t), 3),
        "phase": np.asarray(state["phase"]),
        "stance": stance_intervals(t, np.asarray(state["phase"])),
        "v_d": None if v_d is None else float(v_d),
        "stride_t": np.asarray(strides.get("t_liftoff", []), dtype=float),
        "stride_period": np.asarray(strides.get("period", []), dtype=float),
        "stride_speed": np.asarray(strides.get("speed", []), dtype=float),
        "K_v": np.asarray(strides.get("K_v", []), dtype=float),
        "sigma": np.asarray(strides.get("sigma", []), dtype=float),
        "case": log.run.get("case"),
        "complete": bool(log.complete),
    }


def _shade(axes: Sequence[Any], intervals: list[tuple[float, float]]) -> None:
    for k, ax in enumerate(axes):
        for j, (a, b) in enumerate(intervals):
            ax.axvspan(a, b, color=STANCE_COLOUR, lw=0, zorder=0,
                       label="stance" if j == 0 and k == 0 else None)  # fmt: skip


def plot_run(
    path: str | Path, out: str | Path | None = None, allow_incomplete: bool = False
) -> tuple[Path, dict[str, Any]]:
    """``mjhop plot``: read the log at ``path`` and write the time series to ``out``.

    Parameters
    ----------
    path
        The run log (``.mcap``).
    out
        The figure (None: the log's name with ``.png``).
    allow_incomplete
        Plot what is readable of a truncated or aborted log.

    Returns
    -------
    out : pathlib.Path
        The output path.
    series : dict[str, Any]
        The plotted arrays (:func:`run_series`).

    Raises
    ------
    PlotError
        A bad output path, a missing or damaged log, or nothing to plot.
    mjhop.runlog.LogError
        Not a readable (or, without ``allow_incomplete``, complete) run log.
    mjhop.params.ModelError
        The log's MJCF does not compile or fails the model's checks.
    """
    src = Path(path)
    dest = check_plot_path(out if out is not None else src.with_suffix(".png"))
    log = read_log(src, allow_incomplete)
    series = run_series(log)
    _draw(series, dest, _title(src, series))
    return dest, series


def _title(src: Path, s: dict[str, Any]) -> str:
    bits = [src.name]
    if s["case"]:
        bits.append(f"case {s['case']}")
    if s["v_d"] is not None:
        bits.append(f"v_d = {s['v_d']:+.2f} m/s")
    bits.append(f"{len(s['stride_t'])} strides")
    if not s["complete"]:
        bits.append("INCOMPLETE log")
    return ", ".join(bits)


def _draw(s: dict[str, Any], out: Path, title: str) -> None:
    t = s["t"]
    plt = pyplot()
    with house_style():
        fig, axes = plt.subplots(5, 1, figsize=(9.0, 9.0), sharex=True)
        _shade(axes, s["stance"])
        ax = axes[0]
        ax.plot(t, s["z_G"], color="tab:blue", label="z_G (CoM)")
        ax.set_ylabel("CoM height [m]")
        ax = axes[1]
        ax.plot(t, 1e3 * s["z_A"], color="tab:red", label="z_A (tiptoe)")
        ax.set_ylabel("tiptoe height [mm]")
        ax = axes[2]
        ax.plot(t, s["xdot_G"], color="tab:blue", label="xdot_G")
        if s["v_d"] is not None:
            ax.axhline(s["v_d"], color="k", ls="--", lw=1.0, label="target v_d")
        if len(s["stride_t"]):
            starts = s["stride_t"] - s["stride_period"]
            ax.hlines(s["stride_speed"], starts, s["stride_t"], color="tab:orange", lw=1.6,
                      label="stride mean speed")  # fmt: skip
        ax.set_ylabel("xdot_G [m/s]")
        ax = axes[3]
        if len(s["stride_t"]):
            ax.plot(s["stride_t"], 1e3 * s["K_v"], "o-", color="tab:green", ms=3, label="K_v")
            ax.plot(s["stride_t"], 1e3 * s["sigma"], "s-", color="tab:purple", ms=3,
                    label="sigma")  # fmt: skip
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel("per stride [mm]")
        ax = axes[4]
        for j, (name, colour) in enumerate(zip(("M_B", "M_C", "M_D"), ("C0", "C1", "C2"))):
            ax.plot(t, s["torques"][:, j], color=colour, label=name)
        ax.set_ylabel("torque [N m]")
        ax.set_xlabel("time [s]")
        for ax in axes:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        save_figure(fig, out)
