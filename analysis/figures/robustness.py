"""Pictures of :mod:`mjhop.analysis.robustness.disturbances` and
:mod:`mjhop.analysis.robustness.step_response` reports."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjhop.analysis.figures.paper import check_figure_path, save_figure
from mjhop.analysis.robustness.gsn import INDICATORS, UNITS
from mjhop.pictures.style import house_style, pyplot

#: The symbol of each disturbance: the step height h, the push p.
SYMBOLS = {"step": "h", "push": "p"}
SET_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")


def robustness_figure(doc: dict[str, Any], out: str | Path) -> None:
    """The GSN check: per disturbance and indicator, dg_k/dw in MuJoCo against the reference
    model's linear response.

    Parameters
    ----------
    doc
        A ``mjhop-analyse robustness --json`` report with its ``gsn`` part.
    out
        The image file (.png, .pdf, .svg).

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written.
    """
    path = check_figure_path(out)
    plt = pyplot()
    with house_style():
        fig, axes = plt.subplots(len(INDICATORS), 2, figsize=(9.5, 8.5), sharex=True)
        fig.subplots_adjust(wspace=0.45)
        for col, name in enumerate(("step", "push")):
            part = doc["gsn"][name]
            ref = np.array(part["check"]["reference_response"])
            mj = np.array(part["check"]["mujoco_response"])
            k = np.arange(len(ref))
            for row, ind in enumerate(INDICATORS):
                ax = axes[row, col]
                ax.plot(k, ref[:, row], "-", color="0.3", label="reference, linear")
                ax.plot(k, mj[:, row], "o", ms=3, color="tab:red", label="MuJoCo, simulated")
                ax.set_ylabel(f"d {ind} / d{SYMBOLS[name]}\n[{UNITS[ind]}/{part['per']}]")
                if row == 0:
                    ax.set_title(f"{name} (+-{part['check']['size']:g} {part['per']})")
            axes[-1, col].set_xlabel("stride after the disturbance")
        axes[0, 0].legend(loc="best")
        fig.suptitle(f"Gait sensitivity at v_d = {doc['v_d']:+g} m/s")
        save_figure(fig, path)


def step_response_figure(sets: dict[str, dict[str, Any]], out: str | Path) -> None:
    """Mean speed per stride: the step 0 -> +0.5 -> 0 m/s from the gait, and the run from the
    standing drop, one line per gain set (dashed: with the K_v feed-forward).

    Parameters
    ----------
    sets
        Per gain set's label, its :func:`mjhop.analysis.robustness.step_response.step_responses`
        report (``mjhop-analyse step-response --json``).
    out
        The image file (.png, .pdf, .svg).

    Raises
    ------
    FigureError
        If ``out`` is of an unsupported image type or cannot be written.
    """
    path = check_figure_path(out)
    plt = pyplot()
    with house_style():
        fig, (ax_step, ax_drop) = plt.subplots(1, 2, figsize=(10.0, 3.6))
        for colour, (label, doc) in zip(SET_COLOURS, sets.items(), strict=False):
            runs = [(label, doc, ".-")]
            if "feedforward" in doc:
                runs.append((f"{label} + K_v f.f.", doc["feedforward"], "x--"))
            for name, run, style in runs:
                speeds = [v for seg in run["gait"]["segments"] for v in seg["speeds"]]
                settle = [seg["settling_strides"] for seg in run["gait"]["segments"]]
                ax_step.plot(speeds, style, ms=3, lw=1.0, color=colour,
                             label=f"{name}: settles in {settle}")  # fmt: skip
                drop = run["drop"]
                ax_drop.plot(drop["speeds"], style, ms=3, lw=1.0, color=colour,
                             label=f"{name}: settles in {drop['settling_strides']}")  # fmt: skip
        first = next(iter(sets.values()))
        segs = first["gait"]["segments"]
        target = [seg["v_to"] for seg in segs for _ in seg["speeds"]]
        ax_step.step(range(len(target)), target, where="post", color="0.5", lw=0.8, label="v_d")
        ax_step.set_title(f"v_d step {segs[0]['v_from']:g} -> {segs[0]['v_to']:+g} -> "
                          f"{segs[1]['v_to']:g} m/s from the gait")  # fmt: skip
        ax_drop.axhline(first["drop"]["v_to"], color="0.5", lw=0.8)
        ax_drop.set_title(f"from the standing drop to {first['drop']['v_to']:+g} m/s (ramped)")
        low, high = ax_step.get_ylim()
        ax_step.set_ylim(low, high + 0.6 * (high - low))  # room for the legend above the lines
        for ax, where in ((ax_step, "upper right"), (ax_drop, "lower right")):
            ax.set_xlabel("stride")
            ax.set_ylabel("mean speed [m/s]")
            ax.legend(loc=where, fontsize=7)
        save_figure(fig, path)
