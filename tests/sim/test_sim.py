"""The event-located simulator: the paper's three cases, the emulated impact, event location,
determinism, and the two backends."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from margins import assert_within

from mjhop.control import Phase, stance_torques
from mjhop.gait import begin_run
from mjhop.ideal import impact_velocity, pinned_model
from mjhop.params import CASES, standing_drop
from mjhop.sim import (
    AIRBORNE_HEIGHT,
    FALL_KINDS,
    LIFTOFF_GUARD,
    RAMP_GAIN,
    RAMP_RATE,
    Event,
    RunResult,
    Sampler,
    SimulationError,
    Simulator,
    stepping,
)

SECTION = [0, 2, 3, 4, 5, 8, 9, 10, 11, 12]  # x_A, 4 angles, 4 rates, K_v (along lift-off)


def _drop(v_d: float, **kw: object) -> Simulator:
    sim = Simulator(v_d=v_d, **kw)  # type: ignore[arg-type]
    sim.reset(standing_drop(sim.params))
    return sim


@pytest.fixture(scope="module", params=["A", "B", "C"])
def case_run(request: pytest.FixtureRequest) -> RunResult:
    return _drop(CASES[request.param].v_d).run(150)


def test_cases_hop_stably_at_the_target_speed(case_run: RunResult) -> None:
    assert case_run.fall is None and len(case_run.strides) == 150
    s = case_run.summary()
    assert abs(s["speed_error"]) <= 0.01
    assert s["speed_spread"] <= 0.01
    assert s["toe_apex_spread"] <= 1e-3


def test_touchdown_emulates_the_inelastic_no_slip_impact(case_run: RunResult) -> None:
    settled = case_run.summary()["settled_impacts"]
    assert settled["rebound_speed"] <= 0.02
    assert settled["slip"] <= 1e-4
    assert settled["penetration"] <= 5e-4
    worst = case_run.summary()["worst_impacts"]
    assert all(worst[k] >= settled[k] for k in settled)


@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_joint_velocities_5ms_after_touchdown_match_the_ideal_impact(case: str) -> None:
    """(I - P_c) qdot- (eqs. 5-6) from MuJoCo's own H and tiptoe Jacobian, then 5 ms of stance
    with the tiptoe pinned exactly, against the soft contact at the same instant."""
    sim = _drop(CASES[case].v_d)
    sim.run(40)
    while sim.step() is not Event.TOUCHDOWN:
        pass
    twin = pinned_model()
    import mujoco

    td = mujoco.MjData(twin)
    td.qpos[:] = sim.data.qpos[2:]
    probe = mujoco.MjData(sim.model)
    probe.qpos[:] = sim.data.qpos
    probe.qvel[:] = sim.data.qvel
    td.qvel[:] = impact_velocity(sim.model, probe)[2:]
    for _ in range(50):
        sim.step()
        mujoco.mj_step1(twin, td)
        td.ctrl[:] = stance_torques(
            sim.gains, td.qpos[1], td.qpos[2], td.qpos[3], td.qvel[3], td.energy[0] + td.energy[1]
        )
        mujoco.mj_step2(twin, td)
    assert sim.phase is Phase.STANCE
    assert_within(abs(sim.time - sim.ev.t_touchdown - 0.005), 1e-9, "5 ms")
    soft, ideal = sim.data.qvel[2:], td.qvel
    assert np.linalg.norm(soft - ideal) / np.linalg.norm(ideal) <= 0.05


def _stride_jacobian(sim: Simulator, x0: np.ndarray, eps: float) -> np.ndarray:
    cols = []
    for i in SECTION:
        e = np.zeros(13)
        e[i] = eps
        cols.append((sim.stride_map(x0 + e)[0] - sim.stride_map(x0 - e)[0]) / (2 * eps))
    return np.array(cols).T


@pytest.mark.slow
@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_event_location_makes_the_stride_map_smooth(case: str) -> None:
    """Central differences agree to 5 significant digits for eps from 1e-5 to 1e-7."""
    sim = _drop(CASES[case].v_d)
    sim.run(60)
    x0 = sim.x_hat()
    ref = _stride_jacobian(sim, x0, 1e-6)
    scale = np.abs(ref).max(axis=0)
    for eps in (1e-5, 1e-7):
        rel = np.abs(_stride_jacobian(sim, x0, eps) - ref).max(axis=0) / scale
        assert rel.max() <= 1e-5, (eps, rel)


def _records(sim: Simulator, hops: int) -> list[object]:
    return list(sim.run(hops).strides)


def test_runs_are_bit_identical_twice_and_interleaved() -> None:
    first = _records(_drop(0.5), 8)
    second = _records(_drop(0.5), 8)
    assert first == second
    a, b = _drop(0.5), _drop(-0.3)
    strides_a = []
    while len(strides_a) < 8:
        b.step()
        if a.step() is Event.LIFTOFF:
            strides_a.append(a.last_stride)
    assert strides_a == first


def test_save_run_restore_run_is_bit_identical() -> None:
    sim = _drop(0.5)
    sim.run(3)
    for _ in range(1234):  # somewhere mid-stride
        sim.step()
    snap = sim.save()
    one = sim.run(4)
    sim.restore(snap)
    two = sim.run(4)
    assert one.to_json() == two.to_json()


# Bit for bit holds by construction: one process, one libmujoco, and the C core (built here
# with -ffp-contract=off) does the Python backend's IEEE double operations in the same order.
def _sampled(
    sim: Simulator, t_end: float, cap: int
) -> tuple[np.ndarray, list[tuple[Event, float]]]:
    """The sampler's rows (1 kHz) and the events up to t_end, stepping with the sampler."""
    rows, events = [], []
    for stop in stepping(sim, t_end, Sampler(sim, 1000.0, cap=cap)):
        rows.append(stop.rows)
        if stop.event is not None:
            events.append((stop.event, sim.time))
    return np.concatenate(rows), events


def test_sampled_stepping_matches_between_backends_and_leaves_the_run_unchanged() -> None:
    t_end = 0.9  # two touchdowns, a lift-off
    c, py, plain = _drop(0.5, backend="c"), _drop(0.5, backend="python"), _drop(0.5)
    rows_c, events_c = _sampled(c, t_end, cap=7)  # a small buffer: advance returns when full
    rows_py, events_py = _sampled(py, t_end, cap=300)
    assert rows_c.tobytes() == rows_py.tobytes() and events_c == events_py
    events = []
    while plain.time < t_end:
        event = plain.advance(t_end)
        if event is not None:
            events.append((event, plain.time))
    assert events == events_c and len(events) >= 3
    assert c.x_hat().tobytes() == plain.x_hat().tobytes() == py.x_hat().tobytes()
    # one row per grid time k / 1000, taken within dt/2 of it; at an event, the landed state
    half = 0.5 * plain.dt
    assert len(rows_c) == int((c.time + half) * 1000) + 1
    grid = np.arange(len(rows_c)) / 1000.0
    assert np.all(np.abs(rows_c[:, 0] - grid) < half + 1e-12)


def test_stepping_pauses_where_pause_at_says_and_the_pauses_change_nothing() -> None:
    """``pause_at`` (asked anew before each stretch) hands over at the first step ending at or
    after the time it returns; pausing there leaves the rows, the events and the state as an
    unpaused run has them, bit for bit (same process, same binary)."""
    t_end, pauses = 0.9, [0.0123, 0.3, 0.30004, 0.61, math.inf]
    paused, plain = _drop(0.5), _drop(0.5)
    rows, events, at = [], [], []
    for stop in stepping(paused, t_end, Sampler(paused, 1000.0), pause_at=lambda: pauses[0]):
        rows.append(stop.rows)
        if stop.event is not None:
            events.append((stop.event, paused.time))
        elif paused.time < t_end:
            at.append(paused.time)
            assert pauses[0] <= paused.time < pauses[0] + paused.dt
            pauses.pop(0)
    assert len(at) == 4
    rows_plain, events_plain = _sampled(plain, t_end, cap=256)
    assert np.concatenate(rows).tobytes() == rows_plain.tobytes() and events == events_plain
    assert paused.x_hat().tobytes() == plain.x_hat().tobytes()


def test_fall_is_reported_with_time_and_reason() -> None:
    sim = _drop(0.0)
    sim.law_enabled = False
    result = sim.run(50)
    assert result.fall is not None and result.fall.time > 0
    assert "below" in result.fall.reason
    with pytest.raises(SimulationError, match="fell"):
        sim.step()


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="v_d=nan"):
        Simulator(v_d=float("nan"))
    sim = Simulator()
    with pytest.raises(ValueError, match="13 finite"):
        sim.reset(np.zeros(12))
    with pytest.raises(ValueError, match="hops=0"):
        sim.run(0)
    with pytest.raises(ValueError, match="extra_torque"):
        sim.extra_torque = (1.0, float("inf"), 0.0)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_mujoco_instability_raises_instead_of_handing_on_nan(backend: str) -> None:
    """Without the torque limits, a control beyond MuJoCo's mjMAXVAL is MuJoCo's bad-control
    warning: a SimulationError that carries MuJoCo's own text (which went nowhere else)."""
    sim = _drop(0.0, backend=backend, torque_limits=False)
    sim.extra_torque = (1e12, 0.0, 0.0)
    with pytest.raises(SimulationError, match="mjWARN_BADCTRL.*(?i:ctrl)"):
        sim.advance(1.0)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_an_absurd_torque_within_the_limits_is_a_fall(backend: str) -> None:
    """With the torque limits the same control is clamped to M_B = 500 N m, which throws the
    light foot round: a runaway-joint fall, caught while the state is still sound."""
    sim = _drop(0.0, backend=backend)
    sim.extra_torque = (1e12, 0.0, 0.0)
    assert sim.advance(1.0) is Event.FALL
    assert sim.fall is not None and sim.fall.kind == "runaway"
    assert np.all(np.isfinite(sim.x_hat())) and not sim.data.warning.number.any()
    assert sim.applied_torques()[0] == 500.0


@pytest.mark.parametrize("backend", ["c", "python"])
def test_liftoff_is_where_the_eq9_contact_force_vanishes(backend: str) -> None:
    """The lift-off condition (7) uses lambda of eq. (9); check the simulator's closed form
    against the dense saddle-point system [[H, G^T], [G, 0]] [qdd; lambda] = [Q - C; 0]."""
    import mujoco

    from mjhop.ideal import mass_matrix, tiptoe_jacobian

    sim = _drop(0.0, backend=backend)
    sim.run(3)
    while sim.step() is not Event.TOUCHDOWN:
        pass
    for _ in range(300):  # mid-stance
        sim.step()
    m, d = sim.model, sim.data
    mujoco.mj_forward(m, d)
    H, G = mass_matrix(m, d), tiptoe_jacobian(m, d)
    kkt = np.block([[H, G.T], [G, np.zeros((2, 2))]])
    rhs = np.concatenate([d.qfrc_smooth, np.zeros(2)])
    lam = np.linalg.solve(kkt, rhs)[-2:]
    # measured 1.2e-14 relative (an 8500x margin)
    assert_within(abs(sim.core.rigid_normal_force() + lam[1]), 1e-10 * abs(lam[1]), "lambda_z")
    assert -lam[1] > 0  # the ground pushes in mid-stance
    while sim.step() is not Event.LIFTOFF:
        pass
    assert sim.phase is Phase.FLIGHT
    state = sim.save().mj_state
    sim.ev.phase = int(Phase.STANCE)  # evaluate with the stance torques, as the detector does
    assert sim.landing.force_after(state, 0.0) <= 0.0 < sim.landing.force_after(state, -1e-9)


def test_stride_map_is_continuous_where_liftoff_crosses_a_step_boundary() -> None:
    """Sweep the start along one direction so that the lift-off moves over several time steps:
    the map must stay smooth (no jump, no kink) where its step count changes."""
    sim = _drop(-0.3)
    sim.run(40)
    x0 = sim.x_hat()
    e = np.zeros(13)
    e[8] = 1.0  # foot rate
    s = np.linspace(-2e-2, 2e-2, 41)
    out, steps = [], []
    for si in s:
        x1, _ = sim.stride_map(x0 + si * e)
        out.append(x1[12])
        steps.append(sim.ev.n_steps)
    assert len(set(steps)) >= 4  # the lift-off crossed at least three step boundaries
    fit = np.polyval(np.polyfit(s, out, 3), s)
    # A stale x_G at the landing step once made K_v jump by 6e-6 here (1e-1 of a sample step).
    assert np.abs(out - fit).max() <= 1e-3 * np.abs(np.diff(out)).max()


def test_random_torques_end_in_physics_and_never_leave_the_stance_phase_in_the_air() -> None:
    """Under random residual torques (the Gymnasium environment's residual mode, 10 seeds x
    10 s) every run completes or falls (a physical criterion, FALL_KINDS), never in a MuJoCo
    instability; the light foot chatters (split stances), and the stance phase never runs with
    the tiptoe above AIRBORNE_HEIGHT: higher, the stance ends (measured: at most 0.46 mm).
    Without the torque limits, the airborne-height rule and the fall criteria, 3 of 28 such
    runs end in a MuJoCo instability."""
    counts = {e: 0 for e in Event}
    highest, falls = 0.0, []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        sim = _drop(0.0)
        while sim.time < 10.0 and sim.fall is None:
            sim.extra_torque = rng.uniform(-1, 1, 3) * np.array([40.0, 40.0, 25.0])
            t_end = sim.time + 0.01
            while sim.time < t_end and sim.fall is None:
                event = sim.advance(t_end)  # a SimulationError fails the test
                if event is not None:
                    counts[event] += 1
                if sim.phase is Phase.STANCE:
                    highest = max(highest, float(sim.data.qpos[1]))
        if sim.fall is not None:
            falls.append(sim.fall)
    assert counts[Event.SPLIT_STANCE] > 0 and counts[Event.LIFTOFF] > 30
    assert highest <= AIRBORNE_HEIGHT, highest
    assert all(f.kind in FALL_KINDS for f in falls)


def test_mujoco_prints_nothing_and_writes_no_log_file(tmp_path: Path) -> None:
    """An instability (MuJoCo's BADQACC, as above) in a fresh process whose working directory
    is empty: MuJoCo's text reaches neither stdout nor stderr, and no MUJOCO_LOG.TXT appears;
    it is in the SimulationError."""
    code = """
from mjhop.params import standing_drop
from mjhop.sim import SimulationError, Simulator
for backend in ("c", "python"):
    sim = Simulator(backend=backend, torque_limits=False)
    sim.reset(standing_drop(sim.params))
    sim.extra_torque = (0.0, 0.0, 1e9)
    try:
        sim.run(5)
    except SimulationError as exc:
        assert "The simulation is unstable" in str(exc), exc
    else:
        raise AssertionError("no instability")
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0 and out.stdout == "" and out.stderr == "", out
    assert list(tmp_path.iterdir()) == []


def test_instability_reports_the_time_before_mujoco_resets_the_data() -> None:
    """Without the torque limits, 1e9 N m on the wheel gives accelerations beyond MuJoCo's
    mjMAXVAL: MuJoCo warns (its text goes into the error) and resets data.time to 0; the error
    names the time before that."""
    import re

    for stepwise in (False, True):  # the reset also happens between two step() calls
        sim = _drop(0.0, torque_limits=False)
        sim.run(2)
        sim.extra_torque = (0.0, 0.0, 1e9)
        with pytest.raises(SimulationError, match="BADQACC.*The simulation is unstable") as info:
            if stepwise:
                while True:
                    sim.step()
            else:
                sim.run(40)
        match = re.search(r"t=([0-9.]+) s", str(info.value))
        assert match is not None and float(match.group(1)) > 0.4, str(info.value)


def _stance_forces(sim: Simulator, states: list[np.ndarray], t_td: list[float]) -> np.ndarray:
    """The vertical ground force -lambda_z of eq. (9) by the reference model (independent of
    the simulator's), under the stance law plus the simulator's extra torque, at stance states
    [t, q, qdot] at least LIFTOFF_GUARD after their touchdown."""
    from mjhop.analysis.maps.reference import dynamics as dy

    rc = dy.RodChain.from_params(sim.params)
    forces = []
    for s in states:
        if s[0] - max(t for t in t_td if t <= s[0]) < LIFTOFF_GUARD:
            continue
        q, qdot = s[1:7], s[7:13]
        P = dy.pose(rc, q)
        law = stance_torques(sim.gains, q[3], q[4], q[5], qdot[5], dy.energy(rc, P, q, qdot))
        tau = np.add(law, sim.extra_torque)
        forces.append(-dy.stance_qddot(rc, P, q, qdot, tau)[1][1])
    return np.array(forces)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_no_state_handed_out_lies_past_a_lift_off(backend: str) -> None:
    """A step's eq. (9) force is that of its start, so a lift-off is seen one step late and
    landed in the previous step. Neither a state that step() returns nor a row the sampler
    takes (here at every step, in 10 ms advances) may lie beyond a lift-off: the rigid
    vertical force is >= 0 at every one of them in stance (8 strides; the reference model and
    MuJoCo agree to ~1e-9)."""
    for sampled in (False, True):
        sim = _drop(0.5, backend=backend)
        sim.run(3)
        if sampled:
            sim.sampler = Sampler(sim, 1.0 / sim.dt)
        states: list[np.ndarray] = []
        t_td: list[float] = []
        n_liftoffs = 0
        while n_liftoffs < 8:
            # without a sampler every step is handed out; with it, rows are taken mid-loop
            event = sim.advance(sim.time + 0.01) if sampled else sim.step()
            n_liftoffs += event is Event.LIFTOFF
            if event is Event.TOUCHDOWN:
                t_td.append(sim.time)
            if sim.sampler is not None:
                rows = sim.sampler.take()
                states += [np.array(r[:13]) for r in rows if r[-5] == Phase.STANCE]
            elif event is None and sim.phase is Phase.STANCE:
                states.append(np.concatenate([[sim.time], sim.data.qpos, sim.data.qvel]))
        force = _stance_forces(sim, states, t_td)
        assert len(force) > 8 * 1000 and force.min() >= -1e-6, (sampled, force.min())


SPLIT_TORQUES = [(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (0.0, 0.0, 8.0), (0.0, 0.0, -8.0), (0, 3.0, 0)]


@pytest.mark.parametrize(
    ("backend", "torques"), [("c", SPLIT_TORQUES), ("python", SPLIT_TORQUES[:2])]
)
def test_split_stances_past_a_lift_off_are_lift_offs(
    backend: str, torques: list[tuple[float, float, float]]
) -> None:
    """From the standing drop at -0.5 m/s (with small constant extra torques) the soft contact
    lets go in mid-stance: split stances. One whose state lies past a lift-off was none (the
    rigid force reached zero first; 5 of the 25 here would be such), and the lift-off is
    landed instead. So every split stance state keeps a rigid vertical force >= 0 (reference
    model), the count matches the events, and event times never go back."""
    states: list[np.ndarray] = []
    for tau in torques:
        sim = _drop(-0.5, backend=backend)
        sim.extra_torque = tau
        t_td: list[float] = []
        times: list[float] = []
        found: list[np.ndarray] = []
        n_liftoffs = 0
        while n_liftoffs < 25:
            event = sim.step()
            if event is None:
                continue
            times.append(sim.time)
            n_liftoffs += event is Event.LIFTOFF
            if event is Event.TOUCHDOWN:
                t_td.append(sim.time)
            elif event is Event.SPLIT_STANCE:
                found.append(np.concatenate([[sim.time], sim.data.qpos, sim.data.qvel]))
        assert sim.ev.n_split == len(found) and np.all(np.diff(times) >= 0.0)
        force = _stance_forces(sim, found, t_td)
        assert len(force) == len(found) and force.min() >= -1e-6, (tau, force.min())
        states += found
    assert len(states) >= 2 * len(torques)


def test_stopping_every_step_changes_nothing() -> None:
    """step() after step() (a look-ahead at every stance state) gives the same steps, the
    same strides and the same fall as run() (the fall check runs every 10 steps, so a step
    counted differently moves the fall time)."""

    def falling() -> Simulator:
        sim = _drop(0.3)
        sim.run(3)
        sim.law_enabled = False
        return sim

    a, b = falling(), falling()
    result = a.run(30)
    strides = []
    while b.fall is None:
        if b.step() is Event.LIFTOFF:
            strides.append(b.last_stride)
    assert result.fall is not None and result.fall == b.fall
    assert strides == result.strides and a.ev.n_steps == b.ev.n_steps


@pytest.mark.parametrize("backend", ["c", "python"])
def test_a_torque_change_that_ends_the_stance_lifts_off_where_it_was_made(backend: str) -> None:
    """An extra torque set between calls (a Gymnasium action) that makes the eq. (9) force
    negative at once ends the stance at the state where it was set: the lift-off is not
    landed inside the step before (which ran with the old torques), and time never goes back."""
    sim = _drop(0.0, backend=backend)
    sim.run(5)
    while sim.step() is not Event.TOUCHDOWN:
        pass
    late = sim.save()
    while sim.step() is not Event.LIFTOFF:
        pass
    t_liftoff = sim.time
    sim.restore(late)
    sim.advance(t_liftoff - 0.005)  # late in the stance
    t_k, x_k = sim.time, sim.x_hat()
    assert sim.phase is Phase.STANCE and t_liftoff - 0.0051 < t_k < t_liftoff
    sim.extra_torque = sim.extra_torque  # no change: the stance goes on
    assert sim.step() is None and sim.time > t_k
    sim.restore(late)
    sim.advance(t_k)
    sim.extra_torque = (-200.0, 0.0, 0.0)
    assert sim.step() is Event.LIFTOFF
    assert sim.time == t_k and sim.last_stride.t_liftoff == t_k
    assert np.array_equal(sim.x_hat()[:12], x_k[:12]) and sim.phase is Phase.FLIGHT


def test_the_speed_ramp_moves_v_d_by_its_law_from_stride_to_stride() -> None:
    """From the drop, stride k tracks v_d(k) (eq. 18 with it), and v_d(k+1) = v_d(k) +
    clip(RAMP_GAIN (V - v_d(k)), +-RAMP_RATE), from v_d(1) = 0."""
    sim = Simulator()
    begin_run(sim, "drop", -0.5)
    strides = sim.run(40).strides
    v = 0.0
    for s in strides:
        assert s.v_d == v  # the same Python float operations in the same order
        # derived: both sides are <= 3 roundings of numbers below 1 (see test_cli)
        assert_within(abs(s.sigma - (s.speed - s.v_d) * s.period), 1e-15, "sigma (eq. 18)")
        v += max(-RAMP_RATE, min(RAMP_RATE, RAMP_GAIN * (-0.5 - v)))
    assert strides[15].v_d == pytest.approx(-0.3, abs=1e-12)  # the rate-limited part


def _ramped_run(v: float) -> tuple[float, bool, float]:
    sim = Simulator()
    begin_run(sim, "drop", v)
    result = sim.run(150)
    return v, result.fall is not None, result.summary()["mean_speed"]


@pytest.mark.slow
def test_every_supported_speed_is_reached_from_the_standing_drop() -> None:
    """``mjhop run --speed V --hops 150`` (the ramp is on from the drop): no fall, and the mean
    speed of the last 10 strides within 0.01 m/s of V for V = -0.65, -0.60, ..., +0.65
    (measured: within 6.6e-5). Without the ramp the drop collapses at +-0.6."""
    from concurrent.futures import ProcessPoolExecutor

    speeds = [round(-0.65 + 0.05 * k, 2) for k in range(27)]
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(_ramped_run, speeds))
    for v, fell, mean in results:
        assert not fell and abs(mean - v) <= 0.01, (v, fell, mean)
    sim = Simulator()
    begin_run(sim, "drop", 0.6, ramp=False)
    assert sim.run(60).fall is not None


@pytest.mark.slow
def test_a_foot_thrown_off_the_ground_ends_the_stance_in_both_backends_alike() -> None:
    """Random residual torques (seed 1, 4 s): the stance ends by the airborne-height rule
    times, and the two backends agree on every state, event and stride, bit for bit."""

    def run(backend: str) -> tuple[bytes, list[Event | None], list[float]]:
        rng = np.random.default_rng(1)
        sim = _drop(0.0, backend=backend)
        events: list[Event | None] = []
        thrown = []
        while sim.time < 4.0 and sim.fall is None:
            sim.extra_torque = rng.uniform(-1, 1, 3) * np.array([40.0, 40.0, 25.0])
            t_end = sim.time + 0.01
            while sim.time < t_end and sim.fall is None:
                events.append(sim.advance(t_end))
                if events[-1] is Event.LIFTOFF and sim.data.qpos[1] > AIRBORNE_HEIGHT:
                    thrown.append(sim.time)
        return sim.x_hat().tobytes(), events, thrown

    c, py = run("c"), run("python")
    assert c == py
    assert len(c[2]) >= 3, c[2]  # lift-offs with the tiptoe above AIRBORNE_HEIGHT


def test_a_collapse_from_the_drop_without_the_ramp_is_a_fall() -> None:
    """+0.6 m/s from rest without the ramp: the speed overshoots and the hopper collapses (the
    stance law's energy error reaches hundreds of J); it ends as a fall (measured: collapsed at
    t = 3.06 s), with the state sound, before MuJoCo would go unstable (t = 3.11 s)."""
    sim = Simulator()
    begin_run(sim, "drop", 0.6, ramp=False)
    result = sim.run(60)
    assert result.fall is not None and result.fall.kind in FALL_KINDS
    assert np.all(np.isfinite(sim.x_hat())) and not sim.data.warning.number.any()
