"""The analyser on MuJoCo: cross-check against the reference model, the soft-to-rigid ladder,
the finite-difference step study, worker independence, the speed range and the gait table."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from margins import assert_within

from mjhop.analysis.floquet.compare import ModelResult, compare, solve
from mjhop.analysis.floquet.ladder import ladder
from mjhop.analysis.floquet.monodromy import monodromy
from mjhop.analysis.floquet.multipliers import analyse
from mjhop.analysis.floquet.sweep import evaluate
from mjhop.analysis.maps.mujoco import MuJoCoMap
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.gait import ORBITS_JSON, GaitError, GaitTable, load_gait
from mjhop.params import CASES, SUPPORTED_SPEEDS, Gains
from mjhop.pool import map_ordered
from mjhop.speeds import parse_speeds


@cache
def reference(case: str) -> ModelResult:
    return solve(ReferenceMap.load(CASES[case].v_d))


@cache
def mujoco(case: str) -> ModelResult:
    return solve(MuJoCoMap(Gains(), CASES[case].v_d), reference(case).orbit.x_hat)


@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_mujoco_multipliers_agree_with_the_reference_model(case: str) -> None:
    mj, ref = mujoco(case), reference(case)
    # Newton stops at residual <= 1e-9 (periodic_orbit's tol): this holds by construction
    assert_within(mj.orbit.residual, 1e-8, "orbit residual")
    cmp = compare(mj, ref)
    assert cmp.max_nontrivial_diff <= 0.02
    # Both models label the same multipliers as controlled (eq. 28).
    for a, b in cmp.pairs:
        assert (a.label == "controlled") == (b.label == "controlled"), (a, b)
    assert abs(cmp.orbit_diff["period"]) < 2e-3


@pytest.mark.slow
def test_soft_to_rigid_ladder_converges() -> None:
    rungs = ladder(0.0)
    soft = [r.max_nontrivial_diff for r in rungs if r.stiffness is not None]
    assert len(soft) >= 3
    assert all(b < a for a, b in zip(soft, soft[1:])), soft
    ideal = next(r for r in rungs if r.rung == "ideal contact")
    assert ideal.max_nontrivial_diff <= 2e-3
    assert rungs[-1].rung == "reference" and rungs[-1].max_nontrivial_diff == 0.0


@pytest.mark.slow
def test_finite_difference_step_study() -> None:
    """MuJoCo multipliers change by <= 1e-4 over FD steps from 1e-7 to 1e-5."""
    pmap = MuJoCoMap(Gains(), 0.0)
    orbit = mujoco("B").orbit
    spectra = []
    for eps in (1e-7, 1e-6, 1e-5):
        fl = analyse(monodromy(pmap, orbit, "fd", workers=2, eps=eps))
        spectra.append(np.array([m.mu for m in fl.multipliers if m.label != "structural"]))
    for mu in spectra[1:]:
        assert_within(np.abs(mu - spectra[0]).max(), 1e-4, "mu vs FD step")


def test_fd_monodromy_is_bit_identical_for_any_number_of_workers() -> None:
    pmap = MuJoCoMap(Gains(), 0.0)
    orbit = mujoco("B").orbit
    one = monodromy(pmap, orbit, "fd", workers=1)
    two = monodromy(pmap, orbit, "fd", workers=2)
    np.testing.assert_array_equal(one.DP, two.DP)
    np.testing.assert_array_equal(one.dDP_dPsigma, two.dDP_dPsigma)


@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_torque_limits_never_bind_on_the_orbit_or_its_perturbations(case: str) -> None:
    """The motors' torque limits (the MJCF's ctrlrange) change nothing on the orbit: the FD
    monodromy (its 26 perturbed strides, and those of dDP/dP_sigma) is the same bit for bit
    with the limits lifted, and so are the multipliers."""
    orbit = mujoco(case).orbit
    limited = monodromy(MuJoCoMap(Gains(), CASES[case].v_d), orbit, "fd", workers=2)
    free = monodromy(MuJoCoMap(Gains(), CASES[case].v_d, torque_limits=False), orbit, "fd",
                     workers=2)  # fmt: skip
    np.testing.assert_array_equal(limited.DP, free.DP)
    np.testing.assert_array_equal(limited.dDP_dPsigma, free.dDP_dPsigma)
    assert [m.mu for m in analyse(limited).multipliers] == [m.mu for m in analyse(free).multipliers]


@pytest.mark.slow
def test_supported_speed_range_is_the_stable_range_of_the_sweep() -> None:
    """The ends of SUPPORTED_SPEEDS are stable on MuJoCo; 0.1 m/s beyond them they are not
    (the sweep's bisected edges lie within the 0.02 m/s tolerance of that)."""

    def at(v: float) -> MuJoCoMap:
        return MuJoCoMap(Gains(), v)

    x0 = mujoco("B").orbit.x_hat
    lo, hi = SUPPORTED_SPEEDS
    for v, stable in ((lo, True), (hi, True), (lo - 0.1, False), (hi + 0.1, False)):
        row, _ = evaluate(at, v, x0, workers=2)
        assert row.orbit_stable is stable, row


def test_gait_table_is_fresh_and_its_states_are_on_the_orbit() -> None:
    table = load_gait()
    assert table is not None, f"{ORBITS_JSON} is missing or stale: run mjhop-analyse orbits --write"
    lo, hi = SUPPORTED_SPEEDS
    assert table.v_d[0] == pytest.approx(lo) and table.v_d[-1] == pytest.approx(hi)
    v = float(table.v_d[len(table.v_d) // 2])
    x = table.state(v)
    x_next, _ = MuJoCoMap(Gains(), v)(x)
    residual = x_next - x
    residual[0] = 0.0
    assert_within(np.abs(residual).max(), 1e-7, "table state residual")
    # P_sigma is exempt from the freshness check: on the orbit sigma = 0 (eqs. 18, 22)
    other = Gains().with_(P_sigma=0.35)
    assert table.is_fresh(other)
    x_next, _ = MuJoCoMap(other, v)(x)
    assert_within(np.abs((x_next - x)[1:]).max(), 1e-7, "residual at P_sigma = 0.35")


def test_stale_gait_table_is_not_used(tmp_path: Path) -> None:
    doc = json.loads(ORBITS_JSON.read_text())
    doc["gains"]["P_E"] *= 1.1
    path = tmp_path / "orbits.json"
    path.write_text(json.dumps(doc))
    assert load_gait(path=path) is None
    assert GaitTable.from_json(doc).is_fresh() is False
    with pytest.raises(GaitError, match=r"orbits.json does not fit this run: .* gains \(P_E\)"):
        GaitTable.load(path=path)
    with pytest.raises(GaitError, match=r"other MJCF"):
        GaitTable.load(mjcf=b"<mujoco/>")
    with pytest.raises(GaitError, match=r"nope.json is missing: run mjhop-analyse orbits --write"):
        GaitTable.load(path=tmp_path / "nope.json")
    path.write_text("{")
    with pytest.raises(GaitError, match=r"cannot read .*orbits.json \(JSONDecodeError"):
        GaitTable.load(path=path)


def _analyse(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mjhop.analysis.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_unreachable_speed_names_v_d_and_reason() -> None:
    out = _analyse("floquet", "--speed", "5", "--model", "mujoco")
    assert out.returncode != 0
    assert "v_d = +5" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize("bad", ["0.1:0.5", "a:b:3", "0.5:0.1:3", "0:1:0"])
def test_malformed_speeds_get_a_usage_message(bad: str) -> None:
    out = _analyse("sweep", "--speeds", bad)
    assert out.returncode == 2 and "--speeds" in out.stderr
    with pytest.raises(ValueError, match="malformed --speeds"):
        parse_speeds(bad)


def test_the_speed_grid_points_are_the_decimals_they_stand_for() -> None:
    """Both CLIs read one grammar (mjhop.speeds): -0.8:0.8:17 holds -0.7 and 0, exactly."""
    grid = parse_speeds("-0.8:0.8:17")
    assert grid == [k / 10 for k in range(-8, 9)] and parse_speeds("0.3,-0.1") == [0.3, -0.1]


def test_floquet_both_json_reports_the_matched_difference() -> None:
    out = _analyse("floquet", "--case", "B", "--json", "--workers", "2")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert set(doc["models"]) == {"mujoco", "reference"}
    assert 0 < doc["max_nontrivial_diff"] <= 0.02
    assert set(doc["orbit_diff"]) == {"period", "flight_time", "stance_time", "toe_apex", "K_v"}
    assert len(doc["matched"]) == 8


def _children(pid: int) -> set[int]:
    """Every descendant of ``pid`` (the pool's workers are the forkserver's children)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return set()
    children = {int(c) for c in text.split()}
    return children.union(*(_children(c) for c in children))


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to see the worker processes")
def test_ctrl_c_during_a_sweep_stops_the_workers_and_writes_nothing(tmp_path: Path) -> None:
    from mjhop.sim.backends import build as _core

    _core.load()  # build the C core first: its compiler must not be the child we catch
    png = tmp_path / "stability.png"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mjhop.analysis.cli",
            "sweep",
            "--speeds=-0.3:0.3:7",
            "--png",
            str(png),
            "--workers",
            "2",
            "--quiet",
        ],  # fmt: skip
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's Ctrl-C addresses
        # A background job inherits SIGINT ignored, and Python then leaves it so: restore it.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    workers: set[int] = set()
    deadline = time.monotonic() + 120
    while len(workers) < 3 and time.monotonic() < deadline and proc.poll() is None:
        workers = _children(proc.pid)  # the forkserver, and the pool's workers under it
        time.sleep(0.05)
    assert workers, "the sweep never started its worker processes"
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no PNG, no partial file
    deadline = time.monotonic() + 10  # they exit once they see the caller gone
    while any(Path(f"/proc/{w}").exists() for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(Path(f"/proc/{w}").exists() for w in workers), workers


def _sleep_then(x: float) -> float:
    time.sleep(x)
    return x


def test_a_ctrl_c_during_a_pool_map_stops_it_and_its_workers() -> None:
    """A SIGINT while map_many's pool works (the workers ignore it; the caller cancels what
    has not started and shuts the pool down) ends in KeyboardInterrupt with no worker left.
    Another thread is alive, as after a Dask run, and may be the one the kernel signals."""
    done = threading.Event()
    other = threading.Thread(target=done.wait)
    other.start()
    timer = threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGINT))
    # Python's own Ctrl-C handler, even when this process was started ignoring SIGINT
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer.start()
    before = set(multiprocessing.active_children())
    try:
        with pytest.raises(KeyboardInterrupt):
            map_ordered(_sleep_then, [0.5] * 40, workers=2)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
        done.set()
        other.join()
    assert set(multiprocessing.active_children()) <= before
