"""The periodic gait on a speed grid: ``assets/orbits.json``, read without importing ``analysis``.

``mjhop-analyse orbits --write`` stores, for the default gains on a grid of v_d over the
supported range, the lift-off state x_hat = [q, qdot, K_v] of the periodic orbit (shifted so
that x_G = 0 there), with the SHA-256 of the MJCF and the gains it was computed for. The
simulator's users (the Gymnasium environment, the figures, ``--start gait``) start on the gait
with :meth:`GaitTable.state`, linearly interpolated in v_d. :meth:`GaitTable.load` is the one
reader: it raises :class:`GaitError` naming the reason when the file is missing, unreadable or
stale (its hash or gains do not match the current ones; a test fails until the file is
rewritten); :func:`load_gait` is the same with ``None`` for callers that fall back to the
standing drop. P_sigma is exempt: on the orbit sigma = 0 (eq. 18), so the orbit, K_v
included, does not depend on it (eq. 22).

:func:`start_state` is the initial state of a run, from the standing drop or on the gait;
:func:`begin_run` resets a simulator to it (with the speed ramp from the drop);
:func:`gait_start` puts a simulator on the gait, settling it from the drop when no table fits.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjhop.files import write_text
from mjhop.messages import plain
from mjhop.params import MODEL_XML, N_HAT, Gains, HopperParams, asset, standing_drop
from mjhop.transition import DROP

if TYPE_CHECKING:
    from mjhop.sim import Simulator

ORBITS_JSON = asset("orbits.json")
#: How a run starts: the standing drop, or the lift-off state of the periodic gait at v_d.
STARTS = ("drop", "gait")
#: Hops from the standing drop that settle the gait (measured: A ~150, B and C ~60).
SETTLE_HOPS = {"A": 150, "B": 60, "C": 60}
#: Hops after starting from an interpolated orbit state (not exactly on the grid).
SETTLE_FROM_ORBIT = 5


class GaitError(ValueError):
    """The gait table cannot be used: missing, unreadable, stale, or v_d outside its range."""


def mjcf_sha256(mjcf: bytes | str | Path | None = None) -> str:
    """SHA-256 of an MJCF: its bytes, or the bytes of the file (default the package's).

    Parameters
    ----------
    mjcf
        The MJCF's bytes, or the path of its file (None: the package's ``assets/hopper.xml``).

    Returns
    -------
    str
        The hex digest.
    """
    data = mjcf if isinstance(mjcf, bytes) else Path(mjcf or MODEL_XML).read_bytes()
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class GaitTable:
    """Lift-off states of the periodic gait at increasing speeds ``v_d`` (m/s).

    Attributes
    ----------
    v_d
        The speeds of the orbits (m/s), shape (n,), increasing.
    x_hat
        The lift-off state x_hat = [q, qdot, K_v] of each orbit, shape (n, 13), shifted so
        that x_G = 0.
    period
        The stride period of each orbit (s), shape (n,).
    mjcf_sha256
        SHA-256 of the MJCF the orbits were computed for (:func:`mjcf_sha256`).
    gains
        The gains they were computed with, by name.
    """

    v_d: np.ndarray
    x_hat: np.ndarray
    period: np.ndarray
    mjcf_sha256: str
    gains: dict[str, float]

    def state(self, v_d: float) -> np.ndarray:
        """x_hat on the gait at v_d, interpolated linearly between the table's speeds.

        Parameters
        ----------
        v_d
            Target speed (m/s).

        Returns
        -------
        numpy.ndarray
            x_hat = [q, qdot, K_v], shape (13,).

        Raises
        ------
        ValueError
            ``v_d`` is outside the table's range.
        """
        lo, hi = float(self.v_d[0]), float(self.v_d[-1])
        if not lo <= v_d <= hi:
            raise ValueError(f"v_d={plain(v_d)} is outside the gait table's range [{lo}, {hi}] m/s")
        return np.array([np.interp(v_d, self.v_d, self.x_hat[:, i]) for i in range(N_HAT)])

    def K_v(self, v_d: float) -> float:
        """K_v* (m) of the orbit at v_d, interpolated as :meth:`state`: the table of the K_v
        feed-forward (:attr:`mjhop.sim.Simulator.K_v_feedforward`).

        Parameters
        ----------
        v_d
            Target speed (m/s).

        Returns
        -------
        float
            K_v* (m).

        Raises
        ------
        ValueError
            ``v_d`` is outside the table's range.
        """
        return float(self.state(v_d)[-1])

    def to_json(self) -> dict[str, Any]:
        """The JSON form of ``assets/orbits.json``.

        Returns
        -------
        dict[str, Any]
            ``{"mjcf_sha256": ..., "gains": {...}, "orbits": [{"v_d", "period", "x_hat"}, ...]}``.
        """
        return {
            "mjcf_sha256": self.mjcf_sha256,
            "gains": self.gains,
            "orbits": [
                {"v_d": float(v), "period": float(T), "x_hat": [float(x) for x in xs]}
                for v, T, xs in zip(self.v_d, self.period, self.x_hat)
            ],
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> GaitTable:
        """The table of a parsed JSON document of the form :meth:`to_json` writes.

        Parameters
        ----------
        doc
            The document; its orbits may come in any order (they are sorted by v_d).

        Returns
        -------
        GaitTable
            The table.

        Raises
        ------
        ValueError
            Fewer than two orbits, or an x_hat that is not 13 numbers.
        KeyError
            A key is missing.
        """
        rows = sorted(doc["orbits"], key=lambda r: r["v_d"])
        x_hat = np.array([r["x_hat"] for r in rows], dtype=float)
        if x_hat.ndim != 2 or x_hat.shape[1] != N_HAT or len(rows) < 2:
            raise ValueError(f"orbits table needs >= 2 rows of {N_HAT} numbers")
        return cls(
            v_d=np.array([r["v_d"] for r in rows], dtype=float),
            x_hat=x_hat,
            period=np.array([r["period"] for r in rows], dtype=float),
            mjcf_sha256=str(doc["mjcf_sha256"]),
            gains={k: float(v) for k, v in doc["gains"].items()},
        )

    def mismatch(self, gains: Gains, sha256: str) -> str | None:
        """Why the table does not fit these gains and the MJCF of this SHA-256 (P_sigma is
        exempt).

        Parameters
        ----------
        gains
            The gains of the run.
        sha256
            SHA-256 of the run's MJCF (:func:`mjcf_sha256`).

        Returns
        -------
        str or None
            The reason, or None if the table fits.
        """
        if self.mjcf_sha256 != sha256:
            return "it was computed for another MJCF (SHA-256 differs)"
        other = [
            k
            for k, v in gains.as_dict().items()
            if k != "P_sigma" and not math.isclose(self.gains.get(k, math.nan), v, rel_tol=1e-12)
        ]
        return f"it was computed with other gains ({', '.join(other)})" if other else None

    def is_fresh(self, gains: Gains | None = None, xml_path: str | Path | None = None) -> bool:
        """Computed for this MJCF and these gains (default gains and MJCF)?

        Parameters
        ----------
        gains
            The gains (None: the default :class:`~mjhop.params.Gains`).
        xml_path
            The MJCF file (None: the package's).

        Returns
        -------
        bool
            True if :meth:`mismatch` finds no reason.
        """
        return self.mismatch(gains or Gains(), mjcf_sha256(xml_path)) is None

    def write(self, path: str | Path = ORBITS_JSON) -> None:
        """Write atomically (:func:`mjhop.files.atomic_write`).

        Parameters
        ----------
        path
            The JSON file (default :data:`ORBITS_JSON`).
        """
        write_text(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def load(
        cls,
        gains: Gains | None = None,
        mjcf: bytes | str | Path | None = None,
        path: str | Path | None = None,
    ) -> GaitTable:
        """The table at ``path`` if it fits the gains and the MJCF.

        Parameters
        ----------
        gains
            The gains of the run (None: the default gains).
        mjcf
            The run's MJCF, its bytes or file (None: the package's).
        path
            The table's JSON file (None: :data:`ORBITS_JSON`).

        Returns
        -------
        GaitTable
            The table.

        Raises
        ------
        GaitError
            Naming the file and the reason: it is missing, cannot be read, or does not fit
            the gains or the MJCF.
        """
        path = Path(path if path is not None else ORBITS_JSON)
        try:
            table = cls.from_json(json.loads(path.read_text()))
        except FileNotFoundError:
            raise GaitError(f"{path} is missing: run mjhop-analyse orbits --write") from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise GaitError(f"cannot read {path} ({type(exc).__name__}: {exc})") from None
        why = table.mismatch(gains or Gains(), mjcf_sha256(mjcf))
        if why is not None:
            raise GaitError(f"{path.name} does not fit this run: {why}")
        return table


def load_gait(
    gains: Gains | None = None,
    mjcf: bytes | str | Path | None = None,
    path: str | Path | None = None,
    *,
    warn: bool = False,
) -> GaitTable | None:
    """:meth:`GaitTable.load`, or ``None`` where it raises, for callers that fall back to the
    standing drop.

    Parameters
    ----------
    gains
        The gains of the run (None: the default gains).
    mjcf
        The run's MJCF, its bytes or file (None: the package's).
    path
        The table's JSON file (None: :data:`ORBITS_JSON`).
    warn
        Issue a warning giving the reason when there is no table.

    Returns
    -------
    GaitTable or None
        The table, or None if it cannot be used.
    """
    try:
        return GaitTable.load(gains, mjcf, path)
    except GaitError as exc:
        if warn:
            warnings.warn(
                f"ignoring the gait table: {exc}; resets use the standing drop", stacklevel=3
            )
        return None


def start_state(
    start: str, v_d: float, params: HopperParams, gains: Gains, mjcf: bytes | None = None
) -> np.ndarray:
    """x_hat of a run's start: the standing drop, or the lift-off state of the periodic gait.

    Parameters
    ----------
    start
        ``"drop"``, the standing drop; ``"gait"``, the lift-off state of the periodic gait at
        v_d (:meth:`GaitTable.load` for these gains and ``mjcf``; interpolated between its
        speeds).
    v_d
        Target speed (m/s), used by ``"gait"``.
    params
        The hopper's mechanical parameters, used by ``"drop"``.
    gains
        The gains of the run, which the gait table must fit.
    mjcf
        The MJCF's bytes (None: the package's).

    Returns
    -------
    numpy.ndarray
        x_hat = [q, qdot, K_v], shape (13,).

    Raises
    ------
    GaitError
        ``"gait"`` unless the table fits and covers v_d.
    ValueError
        ``start`` is neither ``"drop"`` nor ``"gait"``.
    """
    if start == "drop":
        return standing_drop(params)
    if start != "gait":
        raise ValueError(f"start={start!r}: choose one of {', '.join(STARTS)}")
    try:
        return GaitTable.load(gains, mjcf).state(v_d)
    except ValueError as exc:
        raise GaitError(f"start 'gait': {exc}") from None


def begin_run(
    sim: Simulator, start: str, v_d: float, *, ramp: bool = True, mjcf: bytes | None = None
) -> None:
    """Reset ``sim`` for a run at v_d from ``start`` (:func:`start_state`). From the standing
    drop, at rest, v_d is ramped up from 0 (:meth:`mjhop.sim.Simulator.ramp`) unless ``ramp``
    is false; on the gait the run tracks v_d from the first stride. (v_d is set before the
    reset, so that a K_v feed-forward takes the start state as it is.) A stride feedback
    (:attr:`mjhop.sim.Simulator.feedback`) corrects a gait start, a lift-off, at once; the
    drop's first correction is at its first lift-off; a feedback with a planned transition
    from the drop to v_d (:mod:`mjhop.transition`) takes the place of the ramp.

    Parameters
    ----------
    sim
        The simulator to reset.
    start
        ``"drop"`` or ``"gait"`` (:data:`STARTS`).
    v_d
        Target speed (m/s).
    ramp
        From the drop, ramp v_d up from 0 (else set it at once).
    mjcf
        The MJCF's bytes, for the gait table's check (None: the package's).

    Raises
    ------
    GaitError
        ``"gait"`` unless the table fits and covers v_d.
    ValueError
        ``start`` is neither ``"drop"`` nor ``"gait"``.
    """
    x_hat = start_state(start, v_d, sim.params, sim.gains, mjcf)
    fb = sim.feedback
    planned = start == "drop" and fb is not None and fb.transition(DROP, v_d) is not None
    if start == "drop" and ramp and not planned:
        sim.ramp(v_d, start=0.0)
    else:
        sim.v_d = v_d
    sim.reset(x_hat)
    if planned:
        sim.arm_drop_transition()
    if start == "gait" and fb is not None:
        sim.apply_feedback()


def gait_start(
    sim: Simulator, settle_hops: int | None = None, case: str | None = None
) -> tuple[np.ndarray, str]:
    """A lift-off state on the periodic gait at ``sim.v_d``, and how it was obtained.

    From the gait table (:func:`load_gait`) when it fits (interpolated states are settled for
    :data:`SETTLE_FROM_ORBIT` more hops), otherwise by ``settle_hops`` hops from the standing
    drop (default :data:`SETTLE_HOPS` of the case, 150 for other speeds). The simulator is left
    at that lift-off.

    Parameters
    ----------
    sim
        The simulator, with ``v_d`` set; it is reset and run.
    settle_hops
        Hops from the standing drop (None: use the gait table if it fits, else
        :data:`SETTLE_HOPS`).
    case
        The case name (``"A"``, ``"B"``, ``"C"``) choosing the default of ``settle_hops``.

    Returns
    -------
    x_hat : numpy.ndarray
        The lift-off state [q, qdot, K_v], shape (13,).
    how : str
        How it was obtained, for messages.

    Raises
    ------
    mjhop.sim.SimulationError
        The hopper fell while settling.
    """
    from mjhop.sim import SimulationError

    table = load_gait(sim.gains) if settle_hops is None else None
    if table is not None and table.v_d[0] <= sim.v_d <= table.v_d[-1]:
        x_hat = table.state(sim.v_d)
        if np.any(np.isclose(table.v_d, sim.v_d, rtol=0.0, atol=1e-12)):
            sim.reset(x_hat)
            return x_hat, "the periodic orbit of assets/orbits.json"
        hops, how = SETTLE_FROM_ORBIT, "assets/orbits.json, interpolated and settled"
        sim.reset(x_hat)
    else:
        hops = settle_hops if settle_hops is not None else SETTLE_HOPS.get(case or "", 150)
        how = f"{hops} hops from the standing drop"
        begin_run(sim, "drop", sim.v_d)  # with the speed ramp from rest
    if hops > 0:
        result = sim.run(hops)
        if result.fall is not None:
            raise SimulationError(f"the hopper fell while settling the gait: {result.fall.reason}")
    x_hat = sim.x_hat()
    sim.v_d = sim.v_target  # a ramp cut short by a small settle_hops ends here
    sim.reset(x_hat)
    return x_hat, how
