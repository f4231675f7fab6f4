"""Issue 23, finding 13: the orbit search finds the gait at every speed of the supported range.

The standing drop tracks v_d from its first stride (no speed ramp): at the ends of
SUPPORTED_SPEEDS that start falls, touches down ill-posed, or leads Newton where MuJoCo cannot
integrate. The search then starts again from the gait table's orbit (the nearest known one).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mjhop.analysis.continuation.family import Setting, build_map
from mjhop.analysis.floquet.orbit import gait_start, periodic_orbit
from mjhop.analysis.floquet.sweep import sweep
from mjhop.analysis.maps.poincare import CONTACT_COORDS
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.params import CASES, SUPPORTED_SPEEDS

LO, HI = SUPPORTED_SPEEDS
ENDS = [LO, round(LO + 0.05, 2), round(HI - 0.05, 2), HI]


def _analyse(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mjhop.analysis.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.slow
@pytest.mark.parametrize("v_d", ENDS)
def test_floquet_finds_a_stable_orbit_on_both_models_at_the_range_ends(v_d: float) -> None:
    out = _analyse("floquet", f"--speed={v_d}", "--json")
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""
    doc = json.loads(out.stdout)
    assert set(doc["models"]) == {"reference", "mujoco"}
    for name, report in doc["models"].items():
        assert report["residual"] <= 1e-9, name
        assert abs(report["mean_speed"] - v_d) < 0.02, (name, report["mean_speed"])
        # the README's claim: both models are stable over -0.6625..+0.6625 m/s
        assert report["internal_stable"] and report["orbit_stable"], (name, report)
    assert doc["max_nontrivial_diff"] <= 0.02


def test_the_reference_orbit_at_the_high_end_comes_from_the_gait_table() -> None:
    """At +0.6 the drop touches down ill-posed; the gait table's orbit is the start."""
    orbit = periodic_orbit(ReferenceMap.load(0.6))
    assert orbit.start == "gait" and orbit.residual <= 1e-9
    assert orbit.info.speed == pytest.approx(0.6, abs=0.02)


def test_the_cases_still_start_from_the_drop() -> None:
    """Where the drop finds the orbit it stays the start (the cases' numbers are unchanged)."""
    orbit = periodic_orbit(ReferenceMap.load(CASES["B"].v_d))
    assert orbit.start == "drop" and orbit.settle_hops > 1


def test_gait_start_puts_a_rigid_maps_tiptoe_on_the_ground() -> None:
    x_ref = gait_start(build_map("reference", Setting(HI + 1.0)))  # clipped to the table
    x_mj = gait_start(build_map("mujoco", Setting(HI)))
    assert x_ref is not None and x_mj is not None
    assert all(x_ref[j] == 0.0 for j in CONTACT_COORDS)
    others = [j for j in range(len(x_mj)) if j not in CONTACT_COORDS]
    assert list(x_ref[others]) == list(x_mj[others])


@pytest.mark.slow
@pytest.mark.parametrize("model", ["reference", "mujoco"])
def test_a_sweep_over_the_range_ends_finds_every_orbit(model: str) -> None:
    """The first orbit from the drop's failure, the second from a far neighbour's."""

    def map_at(v: float):  # type: ignore[no-untyped-def]
        return build_map(model, Setting(v))

    rows, orbits = sweep(map_at, [LO, HI], workers=1)
    assert [r.error for r in rows] == [None, None], rows
    assert all(r.orbit_stable for r in rows), rows
    assert sorted(orbits) == [LO, HI]


@pytest.mark.slow
@pytest.mark.parametrize("v_d", [LO, HI])
def test_robustness_finds_the_reference_orbit_at_the_range_ends(v_d: float) -> None:
    """The gait sensitivity norm's orbit is the reference model's, searched from the drop
    (an ill-posed touchdown at both ends before)."""
    out = _analyse("robustness", f"--speed={v_d}", "--only", "gsn", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["v_d"] == v_d
