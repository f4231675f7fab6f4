"""Gain scheduling in v_d: the schedule's interpolation and file form, the simulator's gains
following v_d at every stride boundary (both backends), the command lines at a fixed speed, and
the scheduled map's parameter derivative in a continuation in v_d."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from margins import EPS, assert_within

from mjhop.analysis.cli import build_parser
from mjhop.analysis.cli import main as analyse_main
from mjhop.analysis.continuation.branches import (
    Request,
    continue_gait,
    default_settings,
    known_orbit,
    node_cuts,
    orbit_at,
    scheduled_path,
)
from mjhop.analysis.continuation.family import GaitFamily, Setting, build_map
from mjhop.analysis.continuation.limits import stride_limits
from mjhop.analysis.design.schedule import energy_schedule, mass, schedule_orbits
from mjhop.analysis.floquet.monodromy import FD_EPS
from mjhop.cli import merge_gains_file
from mjhop.gait import begin_run
from mjhop.params import GAIN_NAMES, Gains, GainsFileError, SettingError, asset, load_gains
from mjhop.schedule import GainSchedule, load_gains_file
from mjhop.sim import Event, Simulator

#: Two gain sets unlike each other in every gain, both hopping stably from the drop to -0.5 m/s.
LOW = Gains(D_B=2.5, D_C=11.0, P=1200.0, D=50.0, P_Pi=0.004, E0=687.0, P_E=9.0, P_r=110.0,
            D_r=30.0, P_sigma=0.15)  # fmt: skip
HIGH = Gains()
SCHEDULE = GainSchedule((-0.6, 0.0, 0.7), (LOW, HIGH, LOW))


# ------------------------------------------------------------------ the schedule itself
def test_nodes_give_their_own_sets_and_gains_are_linear_between() -> None:
    assert SCHEDULE.at(-0.6) == LOW and SCHEDULE.at(0.0) == HIGH and SCHEDULE.at(0.7) == LOW
    lo, hi = LOW.as_dict(), HIGH.as_dict()
    for t in (0.25, 0.5, 0.9):
        got = SCHEDULE.at(-0.6 + 0.6 * t).as_dict()
        for n in GAIN_NAMES:
            # derived: t carries 2 roundings, the interpolation 3 more, on numbers <= |hi|, |lo|
            tol = 8 * EPS * max(abs(lo[n]), abs(hi[n]))
            assert_within(abs(got[n] - (lo[n] + t * (hi[n] - lo[n]))), tol, f"{n} at t={t}")


@pytest.mark.parametrize(
    ("nodes", "sets", "words"),
    [
        ((0.0,), (HIGH,), "at least two nodes"),
        ((0.0, 0.5), (HIGH,), "one gain set per node"),
        ((0.5, 0.0), (HIGH, LOW), "strictly increasing: 0.5 then 0.0"),
        ((0.0, 0.0), (HIGH, LOW), "strictly increasing"),
        ((0.0, float("nan")), (HIGH, LOW), "finite speed"),
    ],
)
def test_bad_schedules_are_one_line_errors(nodes: tuple, sets: tuple, words: str) -> None:
    with pytest.raises(SettingError, match=words) as err:
        GainSchedule(nodes, sets)
    assert "\n" not in str(err.value)


def test_a_speed_outside_the_nodes_is_an_error_not_an_extrapolation() -> None:
    with pytest.raises(SettingError, match=r"v_d=0.71 lies outside .* -0.6 \.\. \+0.7"):
        SCHEDULE.at(0.71)


# ------------------------------------------------------------------ the file
def test_schedule_file_round_trip_is_exact_and_v1_files_load_unchanged(tmp_path: Path) -> None:
    path = tmp_path / "s.json"
    SCHEDULE.write(path, note={"made_by": "test"})
    assert load_gains_file(path) == SCHEDULE
    assert not list(tmp_path.glob(".*.part"))
    for name in ("gains_designed.json", "gains_gsn.json"):
        assert load_gains_file(asset(name)) == load_gains(asset(name))
    with pytest.raises(GainsFileError, match=r"unknown key\(s\) \['schedule'\]"):
        load_gains(path)  # the one-set loader does not take a schedule


def _bad(tmp_path: Path, change: dict) -> str:
    doc = SCHEDULE.as_doc()
    doc.update(change)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(GainsFileError) as err:
        load_gains_file(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    return str(err.value)


def test_bad_schedule_files_name_the_bad_value(tmp_path: Path) -> None:
    doc = SCHEDULE.as_doc()["schedule"]
    bad_gain = [doc["gains"][0], {**doc["gains"][1], "D_r": -1.0}, doc["gains"][2]]
    assert "schedule node 1: nonphysical D_r=-1.0" in _bad(
        tmp_path, {"schedule": {"v_d": doc["v_d"], "gains": bad_gain}}
    )
    assert "strictly increasing" in _bad(
        tmp_path, {"schedule": {"v_d": [0.0, -0.6, 0.7], "gains": doc["gains"]}}
    )
    assert "one gain set per node" in _bad(
        tmp_path, {"schedule": {"v_d": doc["v_d"][:2], "gains": doc["gains"]}}
    )
    assert "unknown key(s) ['gains']" in _bad(tmp_path, {"gains": HIGH.as_dict()})
    assert "'v_d' must be numbers" in _bad(
        tmp_path, {"schedule": {"v_d": [True, 0.0, 0.7], "gains": doc["gains"]}}
    )


# ------------------------------------------------------------------ the simulator
def _strides(sim: Simulator, n: int, follow: GainSchedule | None = None) -> list:
    """n strides; ``follow``: set the gains G(v_d) by hand at every lift-off (where v_d moves)."""
    out = []
    while len(out) < n:
        if sim.step() is Event.LIFTOFF:
            out.append(sim.last_stride)
            if follow is not None:
                sim.gains = follow.at(sim.v_d)
    return out


def _ramped(backend: str, schedule: GainSchedule | None) -> Simulator:
    sim = Simulator(backend=backend)
    sim.schedule = schedule
    begin_run(sim, "drop", -0.5)
    return sim


@pytest.mark.parametrize("backend", ["c", "python"])
def test_scheduled_gains_follow_the_ramp_at_every_stride_boundary(backend: str) -> None:
    """A ramp from the drop to -0.5 m/s with the schedule is the run whose gains are set to
    G(v_d) by hand at every lift-off, bit for bit; the gains in effect are G(v_d) after every
    stride; and the schedule changes the run (it is not a no-op)."""
    sim = _ramped(backend, SCHEDULE)
    scheduled = []
    while len(scheduled) < 30:
        if sim.step() is Event.LIFTOFF:
            scheduled.append(sim.last_stride)
            assert sim.gains == SCHEDULE.at(sim.v_d)
    by_hand = _ramped(backend, None)
    by_hand.gains = SCHEDULE.at(0.0)
    assert _strides(by_hand, 30, follow=SCHEDULE) == scheduled
    assert len({s.v_d for s in scheduled}) > 10  # the ramp moved v_d (and the gains) often
    plain = _strides(_ramped(backend, None), 30)
    assert plain != scheduled


def test_both_backends_agree_bit_for_bit_with_a_schedule() -> None:
    c, py = _ramped("c", SCHEDULE), _ramped("python", SCHEDULE)
    assert _strides(c, 20) == _strides(py, 20)


def test_a_constant_schedule_is_the_plain_controller_bit_for_bit() -> None:
    flat = GainSchedule((-0.6, 0.6), (Gains(), Gains()))
    assert _strides(_ramped("c", flat), 20) == _strides(_ramped("c", None), 20)


def test_a_schedule_is_followed_through_save_and_restore() -> None:
    sim = _ramped("c", SCHEDULE)
    _strides(sim, 3)
    snap, gains = sim.save(), sim.gains
    _strides(sim, 5)
    assert sim.gains != gains
    sim.restore(snap)
    assert sim.gains == gains == SCHEDULE.at(sim.v_d)


def test_the_simulator_refuses_speeds_outside_the_schedule() -> None:
    sim = Simulator()
    sim.schedule = SCHEDULE
    with pytest.raises(SettingError, match="v_d=0.8 lies outside"):
        sim.v_d = 0.8
    with pytest.raises(SettingError, match="v_d=-0.9 lies outside"):
        sim.ramp(-0.9)


# ------------------------------------------------------------------ the command lines
def test_commands_at_a_fixed_speed_evaluate_the_schedule_there(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sched, one = tmp_path / "s.json", tmp_path / "g.json"
    SCHEDULE.write(sched)
    SCHEDULE.at(0.3).write(one)
    docs = []
    for path in (sched, one):
        argv = ["floquet", "--speed", "0.3", "--model", "reference", "--json", "--gains", path]
        assert analyse_main([str(a) for a in argv]) == 0
        doc = json.loads(capsys.readouterr().out)
        del doc["models"]["reference"]["seconds"]  # wall time
        docs.append(doc)
    assert docs[0] == docs[1]
    assert analyse_main(["sweep", "--speeds", "0:0.2:2", "--gains", str(sched)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjhop-analyse sweep: error: --gains: a gain schedule needs one speed")
    assert analyse_main(["floquet", "--speed", "0.8", "--gains", str(sched)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjhop-analyse floquet: error: --gains: v_d=0.8 lies outside the gain")


# ------------------------------------------------------------------ the scheduled map
def test_a_scheduled_path_keeps_the_set_settings_over_G() -> None:
    """Along v_d with a schedule, ``--set`` wins as everywhere: a gain set there stays at its
    value, the other gains are G(p), a spring setting is kept."""
    base = Setting(0.35, {"P_sigma": 0.2, "k_B": 150.0})
    for p in (-0.3, 0.35, 0.6):
        values = scheduled_path(base, SCHEDULE)(p).values
        want = {**SCHEDULE.at(p).as_dict(), "P_sigma": 0.2, "k_B": 150.0}
        assert values == want and SCHEDULE.at(p).P_sigma != 0.2
    with pytest.raises(SettingError, match=r"^v_d=0.9 lies outside"):  # a numpy p, plainly
        scheduled_path(base, SCHEDULE)(np.float64(0.9))


def test_continue_along_v_d_follows_the_schedule_file_not_its_gains_at_the_start(
    tmp_path: Path,
) -> None:
    """``continue --param v_d --gains SCHEDULE``: the path's gains at p are G(p) under the
    ``--set`` overrides. (They were the file's gains at the command's speed, held fixed along the
    branch, so the continuation followed another family than the schedule's.)"""
    sched = tmp_path / "sched.json"
    SCHEDULE.write(sched)
    argv = ["continue", "--param", "v_d", "--from", "0", "--to", "0.6", "--speed", "0.35",
            "--gains", str(sched), "--set", "P_sigma=0.2"]  # fmt: skip
    args = build_parser().parse_args(argv)
    merge_gains_file(args, ("v_d",))
    assert args.set == {"P_sigma": 0.2}
    for p in (0.0, 0.35, 0.6):
        values = scheduled_path(Setting(0.35, args.set), args.schedule)(p).values
        assert values == {**SCHEDULE.at(p).as_dict(), "P_sigma": 0.2}


def test_scheduled_F_p_is_the_total_derivative_with_dG_dv_d() -> None:
    """At v_d = 0.35 (inside the node interval 0 .. 0.7) the scheduled family's F_p (a forward
    difference of the scheduled map in v_d) equals the chain rule P_v + P_G dG/dv_d, each term a
    central difference of the plain map (dG/dv_d exact: (G(0.7) - G(0)) / 0.7). Without the
    P_G dG/dv_d term it would not (checked: that term is far above the tolerance)."""
    v = 0.35
    _, x0 = known_orbit("reference", v)
    fam = GaitFamily("reference", scheduled_path(Setting(v), SCHEDULE), x0)
    ev = fam.evaluate(x0[fam.idx], v)
    assert ev.F_p is not None
    G = SCHEDULE.at(v)
    slope = {n: (LOW.as_dict()[n] - HIGH.as_dict()[n]) / 0.7 for n in GAIN_NAMES}
    h = 1e-4  # central differences: truncation O(h^2) ~ 1e-8 against a map noise ~1e-12 / h

    def image(v_d: float, gains: Gains) -> np.ndarray:
        return build_map("reference", Setting(v_d, gains.as_dict()))(x0)[0][fam.idx]

    def moved(s: float) -> Gains:
        return Gains(**{n: G.as_dict()[n] + s * slope[n] for n in GAIN_NAMES})

    P_v = (image(v + h, G) - image(v - h, G)) / (2 * h)
    P_G = (image(v, moved(h)) - image(v, moved(-h))) / (2 * h)
    # The forward difference's own error is ~ its step times P'': estimated from the same
    # difference at twice the step, which differs from it by that much; the tolerance is 3x it
    # (the central differences' O(h^2) and the map's ~1e-12 noise / step lie far below).
    step = FD_EPS * (1 + v)  # the family's step (GaitFamily._dp)
    twice = (image_scheduled(fam, x0, v + 2 * step) - image_scheduled(fam, x0, v)) / (2 * step)
    tol = 3 * float(np.max(np.abs(twice - ev.F_p))) + 1e-12 / step
    assert_within(float(np.max(np.abs(ev.F_p - (P_v + P_G)))), tol, "F_p against the chain rule")
    assert float(np.max(np.abs(P_G))) > 100 * tol


def image_scheduled(fam: GaitFamily, x0: np.ndarray, v_d: float) -> np.ndarray:
    return build_map("reference", fam.path(v_d))(x0)[0][fam.idx]


# ------------------------------------------------------------------ the range schedule
def test_the_energy_schedule_holds_the_hop_energy_above_the_forward_kinetic_energy() -> None:
    """Inside |v_d| <= v_in the base set; at the outer nodes E0 - m v^2 / 2 is the base's
    E0 - m v_in^2 / 2 + dE (to rounding), the other nine gains the base's; between two nodes
    h apart the linear E0 lies above m v^2 / 2 + const by at most m h^2 / 8 (the chord of a
    parabola), so the hop's energy never drops below the nodes'."""
    base = load_gains(asset("gains_designed.json"))
    sched = energy_schedule(base, 0.65, [-1.0, -0.8, 0.8, 0.9, 1.0], 10.0)
    m = mass()
    assert sched.nodes == (-1.0, -0.8, -0.65, 0.65, 0.8, 0.9, 1.0)
    assert sched.at(-0.65) == sched.at(0.0) == sched.at(0.65) == base
    hop = base.E0 - 0.5 * m * 0.65**2 + 10.0
    for v in (-1.0, -0.8, 0.8, 0.9, 1.0):
        g = sched.at(v)
        assert g.with_(E0=base.E0) == base
        assert_within(abs(g.E0 - 0.5 * m * v * v - hop), 8 * EPS * g.E0, f"hop energy at {v}")
    chord = sched.at(0.85).E0 - (hop + 0.5 * m * 0.85**2)
    assert 0 < chord <= m * 0.1**2 / 8 * (1 + 1e-9)


def test_reference_peak_torques_agree_with_mujoco_on_the_gait() -> None:
    """The peak |M_B|, |M_C|, |M_D| of the law on the reference orbit (sampled dense output)
    against the motors' applied torques in MuJoCo over three strides on the gait at +0.5 m/s:
    measured within 0.5 % (1.3 % at -0.3 m/s); 3 % allowed for the soft contact (the same
    share by which the two models' multipliers differ), and all below the MJCF's limits."""
    sim = Simulator()
    begin_run(sim, "gait", 0.5)
    peak, lifts = np.zeros(3), 0
    while lifts < 6:
        event = sim.step()
        if lifts >= 3:
            peak = np.maximum(peak, np.abs(sim.applied_torques()))
        lifts += event is Event.LIFTOFF
    setting, x_hat = known_orbit("reference", 0.5)
    lim = stride_limits(setting, x_hat)
    for k, name in enumerate(("M_B", "M_C", "M_D")):
        ref = lim["peak_torques"][k]
        assert_within(abs(peak[k] - ref) / ref, 0.03, f"peak {name}")
        assert ref < lim["torque_limits"][k] == sim.torque_limits[k]
    assert lim["lambda_z_after_impact"] < 0  # a well-posed touchdown: the ground pushes


@pytest.mark.slow
def test_node_cuts_split_a_branch_at_the_nodes_between_its_ends_in_its_order() -> None:
    nodes = SCHEDULE.nodes
    assert node_cuts(-0.1, 0.1, nodes) == [-0.1, 0.0, 0.1]
    assert node_cuts(0.8, -0.7, nodes) == [0.8, 0.7, 0.0, -0.6, -0.7]
    assert node_cuts(0.0, 0.7, nodes) == [0.0, 0.7]  # a node at an end is no cut
    assert node_cuts(0.1, 0.2, ()) == [0.1, 0.2]


@pytest.mark.slow
def test_a_continuation_along_v_d_crosses_a_schedule_node() -> None:
    """Across the node v_d = 0 (G kinked there: LOW on both sides, HIGH at 0) the branch is
    followed piece by piece and reaches its end; at the node it is the default-gain orbit of
    v_d = 0 (G(0) = HIGH, the defaults), within the Newton bound of the other test. (In one
    piece the pseudo-arclength step stalled at the node.)"""
    req = Request("reference", "v_d", -0.1, 0.1, Setting(-0.1), default_settings(-0.1, 0.1),
                  switch=False, schedule=SCHEDULE)  # fmt: skip
    main = continue_gait(req).branches[0]
    assert main.end == "reached p = 0.1"
    at_node = [pt for pt in main.points if pt.p == 0.0]
    assert len(at_node) == 2  # the end of one piece, the start of the next
    _, x0 = known_orbit("reference", 0.0)
    fam = GaitFamily("reference", scheduled_path(Setting(0.0), SCHEDULE), x0)
    F_u = at_node[0].ev.F_u  # DP - I on the solved coordinates
    assert F_u is not None
    bound = float(np.linalg.norm(np.linalg.inv(F_u), 2)) * 2 * np.sqrt(fam.dim) * 1e-9
    for pt in at_node:
        diff = float(np.linalg.norm(pt.u - x0[fam.idx]))
        assert_within(diff, bound, "the branch at the node against the default-gain orbit")


def test_orbits_continued_along_the_schedule_are_the_fixed_points_at_its_gains() -> None:
    """The orbit at +0.85 m/s continued along the schedule (through its nodes at 0.65, 0.7 and
    0.8) is the orbit at the fixed setting (0.85, G(0.85)) found by the default homotopy from
    the default-gain orbit, another path to the same fixed point. Both are Newton-corrected to
    max |F| <= 1e-9 (:data:`mjhop.analysis.continuation.branches.HOMOTOPY`), so they differ by at
    most
    ||(DP - I)^-1|| 2 sqrt(n) 1e-9 on the n solved coordinates (derived; DP at the orbit)."""
    base = load_gains(asset("gains_designed.json"))
    sched = energy_schedule(base, 0.65, [0.7, 0.8, 0.9], 10.0)
    points, ends = schedule_orbits(sched, [0.85])
    assert ends == [] and [p.point.v_d for p in points] == [0.0, 0.85]
    along = points[1].point
    direct = orbit_at("reference", Setting(0.85, sched.at(0.85).as_dict()))[0]
    fam = GaitFamily("reference", scheduled_path(Setting(0.85), sched), direct)
    A = along.mono.DP[np.ix_(fam.idx, fam.idx)] - np.eye(fam.dim)
    bound = float(np.linalg.norm(np.linalg.inv(A), 2)) * 2 * np.sqrt(fam.dim) * 1e-9
    diff = float(np.linalg.norm((along.x_hat - direct)[fam.idx]))
    assert_within(diff, bound, "orbit along the schedule against the direct homotopy")
    assert along.worst < 1.0 and points[1].limits["required_friction"] < 1.5
