"""The periodic gait on a speed grid: ``assets/orbits.json``, read without importing ``analysis``.

``mjhop-analyse orbits --write`` stores, for the default gains on a grid of v_d over the
supported range, the lift-off state x_hat = [q, qdot, K_v] of the periodic orbit (shifted so
that x_G = 0 there), with the SHA-256 of the MJCF and the gains it was computed for. The
simulator's users (the Gymnasium environment, the figures) start on the gait with
:meth:`GaitTable.state`, linearly interpolated in v_d. A table whose hash or gains do not
match the current ones is stale: :func:`load_gait` then returns ``None`` (callers fall back to
the standing drop) and a test fails until the file is rewritten. P_sigma is exempt: on the
orbit sigma = 0 (eq. 18), so the orbit, K_v included, does not depend on it (eq. 22).
:func:`start_state` is the initial state of a run, from the standing drop or on the gait;
:func:`begin_run` resets a simulator to it (with the speed ramp from the drop).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjhop.params import MODEL_XML, N_HAT, Gains, HopperParams, asset, standing_drop

if TYPE_CHECKING:
    from mjhop.sim import Simulator

ORBITS_JSON = asset("orbits.json")
#: How a run starts: the standing drop, or the lift-off state of the periodic gait at v_d.
STARTS = ("drop", "gait")


def mjcf_sha256(xml_path: str | Path | None = None) -> str:
    """SHA-256 of the MJCF file's bytes."""
    return hashlib.sha256(Path(xml_path or MODEL_XML).read_bytes()).hexdigest()


@dataclass(frozen=True)
class GaitTable:
    """Lift-off states of the periodic gait at increasing speeds ``v_d`` (m/s)."""

    v_d: np.ndarray
    x_hat: np.ndarray
    period: np.ndarray
    mjcf_sha256: str
    gains: dict[str, float]

    def state(self, v_d: float) -> np.ndarray:
        """x_hat on the gait at v_d, interpolated; an error outside the table's range."""
        lo, hi = float(self.v_d[0]), float(self.v_d[-1])
        if not lo <= v_d <= hi:
            raise ValueError(f"v_d={v_d} is outside the gait table's range [{lo}, {hi}] m/s")
        return np.array([np.interp(v_d, self.v_d, self.x_hat[:, i]) for i in range(N_HAT)])

    def to_json(self) -> dict[str, Any]:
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
        """Why the table does not fit these gains and the MJCF of this SHA-256 (None: it fits;
        P_sigma is exempt)."""
        if self.mjcf_sha256 != sha256:
            return "it was computed for another MJCF (SHA-256 differs)"
        other = [
            k
            for k, v in gains.as_dict().items()
            if k != "P_sigma" and not math.isclose(self.gains.get(k, math.nan), v, rel_tol=1e-12)
        ]
        return f"it was computed with other gains ({', '.join(other)})" if other else None

    def is_fresh(self, gains: Gains | None = None, xml_path: str | Path | None = None) -> bool:
        """Computed for this MJCF and these gains (default gains and MJCF)?"""
        return self.mismatch(gains or Gains(), mjcf_sha256(xml_path)) is None

    def write(self, path: str | Path = ORBITS_JSON) -> None:
        """Write atomically (temporary file, then rename)."""
        path = Path(path)
        tmp = path.with_suffix(".json.part")
        tmp.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        tmp.replace(path)


def load_gait(
    gains: Gains | None = None,
    xml_path: str | Path | None = None,
    path: str | Path = ORBITS_JSON,
) -> GaitTable | None:
    """The gait table if it exists and is fresh for these gains and MJCF, else ``None``."""
    path = Path(path)
    if not path.is_file():
        return None
    table = GaitTable.from_json(json.loads(path.read_text()))
    return table if table.is_fresh(gains, xml_path) else None


def start_state(
    start: str, v_d: float, params: HopperParams, gains: Gains, mjcf: bytes | None = None
) -> np.ndarray:
    """x_hat of a run's start: ``"drop"``, the standing drop; ``"gait"``, :func:`gait_state`."""
    if start == "drop":
        return standing_drop(params)
    if start != "gait":
        raise ValueError(f"start={start!r}: choose one of {', '.join(STARTS)}")
    return gait_state(v_d, gains, mjcf)


def begin_run(
    sim: Simulator, start: str, v_d: float, *, ramp: bool = True, mjcf: bytes | None = None
) -> None:
    """Reset ``sim`` for a run at v_d from ``start`` (:func:`start_state`). From the standing
    drop, at rest, v_d is ramped up from 0 (:meth:`mjhop.sim.Simulator.ramp`) unless ``ramp``
    is false; on the gait the run tracks v_d from the first stride."""
    sim.reset(start_state(start, v_d, sim.params, sim.gains, mjcf))
    if start == "drop" and ramp:
        sim.ramp(v_d, start=0.0)
    else:
        sim.v_d = v_d


def gait_state(v_d: float, gains: Gains, mjcf: bytes | None = None) -> np.ndarray:
    """The lift-off state of the periodic gait at v_d from ``assets/orbits.json``
    (interpolated between its speeds); an error unless the table fits the MJCF (``mjcf``: its
    bytes; default the package's) and the gains, and covers v_d."""
    sha = hashlib.sha256(mjcf if mjcf is not None else MODEL_XML.read_bytes()).hexdigest()
    try:
        table = GaitTable.from_json(json.loads(ORBITS_JSON.read_text()))
    except FileNotFoundError:
        raise ValueError(
            f"start 'gait' needs {ORBITS_JSON}: run mjhop-analyse orbits --write"
        ) from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(
            f"start 'gait': cannot read {ORBITS_JSON} ({type(exc).__name__}: {exc})"
        ) from None
    why = table.mismatch(gains, sha)
    if why is not None:
        raise ValueError(f"start 'gait': {ORBITS_JSON.name} does not fit this run: {why}")
    try:
        return table.state(v_d)
    except ValueError as exc:
        raise ValueError(f"start 'gait': {exc}") from None
