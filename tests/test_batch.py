"""`mjhop batch`: grid parsing, one complete log per run, summaries, executors, resume, errors."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from mjhop import batch, runlog
from mjhop.cli import main
from mjhop.gait import GaitTable, begin_run
from mjhop.params import MODEL_XML, Gains, HopperParams
from mjhop.runlog import schema as rs
from mjhop.sim import Simulator
from mjhop.speeds import parse_speeds

SPEEDS = "-0.6:0.6:13"
GRID_SPEEDS = [k / 10 for k in range(-6, 7)]
FAST_HOPS = "4"
#: The keys of `mjhop run --json` a summary row carries.
RUN_JSON_KEYS = {"v_d", "hops", "fell", "fall", "split_stances", "summary"}


def run_batch_cli(out: Path, *extra: str, hops: str = FAST_HOPS) -> int:
    return main(["batch", "--speeds", SPEEDS, "--hops", hops, "--out", str(out), *extra])


def runs_without_wall_times(out: Path) -> list[dict[str, Any]]:
    doc = json.loads((out / batch.SUMMARY_JSON).read_text())
    for row in doc["runs"]:
        assert isinstance(row.pop("wall_time"), float)
    runs: list[dict[str, Any]] = doc["runs"]
    return runs


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("batch") / "two"
    assert run_batch_cli(out, "--workers", "2") == 0
    return out


def test_parse_speeds_and_gain_sets() -> None:
    assert parse_speeds(SPEEDS) == GRID_SPEEDS
    assert parse_speeds("0.5:0.5:1") == [0.5]
    assert parse_speeds("0.1,-0.2") == [0.1, -0.2]
    for bad in (
        "1:2",
        "0:1:0",
        "0:1:1",
        "0:1:2.5",
        "a:b:3",
        "",
        "0.1,,0.2",
        "nan",
        "0:inf:3",
        "0.5:0.1:3",
    ):
        with pytest.raises(ValueError, match="malformed --speeds"):
            parse_speeds(bad)
    assert batch.parse_set(["P_sigma=0.1,0.2", "D=50"]) == {"P_sigma": [0.1, 0.2], "D": [50.0]}
    with pytest.raises(batch.BatchError, match=r"unknown parameter 'Q'; known: D_B"):
        batch.parse_set(["Q=1"])
    for bad in ("P_sigma", "P_sigma=", "=1", "P=1,x"):
        with pytest.raises(batch.BatchError, match="malformed --set"):
            batch.parse_set([bad])
    for bad, what in (("P=nan", "nonphysical P=nan"), ("k_B=600,-1", "nonphysical k_B=-1.0")):
        with pytest.raises(batch.BatchError, match=what):
            batch.parse_set([bad])


def test_spring_settings_patch_each_runs_mjcf() -> None:
    sets = batch.parse_set(["k_B=500,700", "P=900"])
    specs = batch.make_grid([0.0], sets, 3)
    base = MODEL_XML.read_bytes()
    for spec, k_B in zip(specs, (500.0, 700.0), strict=True):
        model = mujoco.MjModel.from_xml_string(spec.mjcf(base).decode())
        assert HopperParams.from_model(model).k_B == k_B
        assert spec.gains.P == 900.0 and "k_B" not in spec.gains.as_dict()
    no_springs = batch.make_grid([0.0], {"P": [900.0]}, 3)[0]
    assert no_springs.mjcf(base) is base
    with pytest.raises(batch.BatchError, match="given twice"):
        batch.parse_set(["P=1", "P=2"])


def test_grid_combines_gains_outer_and_speeds_inner() -> None:
    specs = batch.make_grid([0.0, 0.5], {"P_sigma": [0.1, 0.2]}, 3)
    assert [(s.index, s.v_d, s.changes) for s in specs] == [
        (0, 0.0, {"P_sigma": 0.1}),
        (1, 0.5, {"P_sigma": 0.1}),
        (2, 0.0, {"P_sigma": 0.2}),
        (3, 0.5, {"P_sigma": 0.2}),
    ]
    assert specs[3].file == "run003_vd+0.5000_P_sigma=0.2.mcap"
    assert specs[3].gains == Gains(P_sigma=0.2)
    assert len({s.file for s in batch.make_grid(GRID_SPEEDS, {}, 1)}) == 13


def test_one_complete_log_per_run_and_the_summaries(two_workers: Path) -> None:
    doc = json.loads((two_workers / batch.SUMMARY_JSON).read_text())
    runs = doc["runs"]
    assert [r["run"] for r in runs] == list(range(13))
    assert [r["v_d"] for r in runs] == GRID_SPEEDS
    files = sorted(p.name for p in two_workers.iterdir())
    assert files == sorted([r["file"] for r in runs] + [batch.SUMMARY_JSON, batch.SUMMARY_CSV])
    for row in runs:
        assert RUN_JSON_KEYS <= set(row) and row["error"] is None
        log = runlog.read_run(two_workers / row["file"])
        assert log.run["v_d"] == row["v_d"] and log.gains == Gains(**row["gains"])
        result = log.result
        assert result is not None
        for key in RUN_JSON_KEYS:
            assert rs.dumps(row[key]) == rs.dumps(result[key]), key
        assert row["n_strides"] == len(log.strides["index"]) == int(FAST_HOPS)
        assert row["toe_apex"] == float(np.mean(log.strides["toe_apex"][-10:]))
        assert row["wall_time"] == log.metadata[rs.RESULT_META]["wall_time"]
    # a row holds the same numbers as `mjhop run --json` at that speed
    sim = Simulator(Gains())
    begin_run(sim, "drop", runs[9]["v_d"])  # v_d ramped up from rest, as the batch does
    plain = sim.run(int(FAST_HOPS)).to_json()
    assert rs.dumps(runs[9]["summary"]) == rs.dumps(plain["summary"])
    with (two_workers / batch.SUMMARY_CSV).open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == 13
    for line, row in zip(table, runs):
        assert line["file"] == row["file"] and float(line["v_d"]) == row["v_d"]
        assert float(line["mean_speed"]) == row["summary"]["mean_speed"]
        assert float(line["P_sigma"]) == row["gains"]["P_sigma"] == 0.2
        assert float(line["settled_impacts.slip"]) == row["summary"]["settled_impacts"]["slip"]
        assert line["fell"] == str(row["fell"])


def test_results_do_not_depend_on_the_number_of_workers(two_workers: Path, tmp_path: Path) -> None:
    assert run_batch_cli(tmp_path / "one", "--workers", "1") == 0
    assert runs_without_wall_times(tmp_path / "one") == runs_without_wall_times(two_workers)


def dask_batch(out: Path, hops: str) -> float:
    """The batch on a local Dask cluster of 2 worker processes; its wall time."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        t0 = time.perf_counter()
        assert run_batch_cli(out, "--scheduler", cluster.scheduler_address, hops=hops) == 0
        return time.perf_counter() - t0


def test_a_dask_cluster_gives_the_same_summary(two_workers: Path, tmp_path: Path) -> None:
    dask_batch(tmp_path / "dask", FAST_HOPS)
    assert runs_without_wall_times(tmp_path / "dask") == runs_without_wall_times(two_workers)


def test_resume_reruns_only_the_missing_runs(two_workers: Path, tmp_path: Path) -> None:
    out = tmp_path / "resumed"
    shutil.copytree(two_workers, out)
    (out / batch.SUMMARY_JSON).unlink()
    (out / batch.SUMMARY_CSV).unlink()
    runs = json.loads((two_workers / batch.SUMMARY_JSON).read_text())["runs"]
    gone = [runs[i]["file"] for i in (0, 5, 12)]
    for name in gone:
        (out / name).unlink()
    # a run killed mid-way leaves only a .part file
    cut = out / runs[7]["file"]
    killed = runlog.part_path(cut, 1)
    killed.write_bytes(cut.read_bytes()[:5000])
    cut.unlink()
    kept = {p.name: p.stat().st_mtime_ns for p in out.glob("*.mcap")}
    assert len(kept) == 9
    assert run_batch_cli(out, "--workers", "2", "--resume") == 0
    assert runs_without_wall_times(out) == runs_without_wall_times(two_workers)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.mcap") if p.name in kept} == kept
    assert sorted(p.name for p in out.glob("*.mcap")) == sorted(r["file"] for r in runs)
    assert list(out.glob("*.part")) == [killed]  # a killed run's part file is kept, whole
    assert killed.read_bytes() == (two_workers / runs[7]["file"]).read_bytes()[:5000]
    # a complete file of another run under the same name is not taken for this one
    assert run_batch_cli(out, "--resume", hops="5") == 2


def test_bad_input_fails_in_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "file.txt").write_text("x")
    cases = [
        (["--speeds", "1:2", "--out", str(tmp_path / "a")], "malformed --speeds"),
        (["--speeds", "-0.6:0.6:x", "--out", str(tmp_path / "a")], "malformed --speeds"),
        (["--speeds", "0", "--set", "Q=1", "--out", str(tmp_path / "a")], "unknown parameter 'Q'"),
        (["--speeds", "0", "--set", "P_sigma", "--out", str(tmp_path / "a")], "malformed --set"),
        (["--speeds", "0", "--out", str(tmp_path / "file.txt" / "b")], "Not a directory"),
        (["--speeds", "0", "--out", str(tmp_path / "file.txt")], "not a directory"),
        (["--speeds", "0", "--xml", str(tmp_path / "no.xml"), "--out", str(tmp_path / "a")],
         "cannot read MJCF file"),
    ]  # fmt: skip
    for argv, msg in cases:
        assert main(["batch", "--hops", "1", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and err.startswith("mjhop batch: error: ") and msg in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


@pytest.mark.slow
def test_the_13_speed_40_hop_batch_local_dask_and_killed_then_resumed(tmp_path: Path) -> None:
    """A batch of 13 speeds x 40 hops on 2 workers; the same on a Dask LocalCluster;
    killed (SIGKILL, the whole process group) half-way and resumed."""
    t0 = time.perf_counter()
    assert run_batch_cli(tmp_path / "local", "--workers", "2", hops="40") == 0
    t_local = time.perf_counter() - t0
    want = runs_without_wall_times(tmp_path / "local")
    # every run hops 40 strides, falls, or blows up numerically (SimulationError: no final file,
    # its aborted log stays as FILE.part)
    names = [s.file for s in batch.make_grid(GRID_SPEEDS, {}, 40)]
    for row, name in zip(want, names):
        assert row["fell"] or row["error"] or row["n_strides"] == 40
        assert row["file"] == (None if row["error"] else name)
    finished = sorted(r["file"] for r in want if r["file"])
    aborted = sorted(n + ".part" for r, n in zip(want, names) if r["error"])
    t_dask = dask_batch(tmp_path / "dask", "40")
    assert runs_without_wall_times(tmp_path / "dask") == want

    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "mjhop.cli", "batch", "--speeds", SPEEDS, "--hops", "40",
           "--out", str(out), "--workers", "2"]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 300
        while len(list(out.glob("*.mcap"))) < 6 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the batch finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(60)
    done = sorted(p.name for p in out.glob("*.mcap"))
    assert 6 <= len(done) < len(finished) and not (out / batch.SUMMARY_JSON).exists()
    assert all(runlog.read_summary(out / name) is not None for name in done)  # whole, by name
    t0 = time.perf_counter()
    assert run_batch_cli(out, "--workers", "2", "--resume", hops="40") == 0
    t_resume = time.perf_counter() - t0
    got = runs_without_wall_times(out)
    assert got == want
    assert [r["run"] for r in got] == list(range(13))
    assert sorted(p.name for p in out.glob("*.mcap")) == finished
    # the aborted runs' logs, and the part files of the runs the kill cut (at most one per
    # worker, each kept under its writer's pid: recoverable, never overwritten by the resume)
    parts = sorted(p.name for p in out.glob("*.part"))
    stems = [p.split(".mcap.")[0] + ".mcap" for p in parts]
    assert all(re.fullmatch(r"run\d{3}_.*\.mcap\.\d+\.part", p) for p in parts), parts
    cut = [s for s in stems if s + ".part" not in aborted]
    assert len(cut) <= 2 and set(cut) <= set(finished)
    assert sorted(set(stems) - set(cut)) == [a.removesuffix(".part") for a in aborted]
    print(f"13x40 batch: 2 workers {t_local:.1f} s, Dask LocalCluster(2) {t_dask:.1f} s, "
          f"killed after {len(done)}/13 runs, resume {t_resume:.1f} s; "
          f"{sum(bool(r['fell']) for r in want)} fell, {len(aborted)} SimulationError")  # fmt: skip


def test_a_batch_on_the_gait_hops_the_whole_grid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--start gait: every run starts on its periodic orbit (assets/orbits.json has these
    speeds), so it hops at v_d from the first stride, the ends of the grid included (from the
    standing drop, +-0.6 m/s collapse after ~3 s: outside the gait's basin)."""
    out = tmp_path / "gait"
    assert run_batch_cli(out, "--workers", "2", "--start", "gait", "--set", "P_sigma=0.1") == 0
    runs = runs_without_wall_times(out)
    assert [r["v_d"] for r in runs] == GRID_SPEEDS
    for r in runs:
        assert r["start"] == "gait" and r["error"] is None and r["fell"] is False
        assert r["n_strides"] == int(FAST_HOPS)
        assert abs(r["summary"]["speed_error"]) <= 1e-6 and r["summary"]["speed_spread"] <= 1e-6
        log = runlog.read_run(out / r["file"])
        assert log.run["start"] == "gait"
        assert log.initial_state.tolist() == GaitTable.load(Gains()).state(r["v_d"]).tolist()
    capsys.readouterr()
    # the same directory with the other start is another batch: resume refuses it
    assert run_batch_cli(out, "--resume", "--set", "P_sigma=0.1") == 2
    assert "start differ" in capsys.readouterr().err
    bad = [
        (["--speeds", "0.8"], "outside the gait table's range"),
        (["--speeds", "0", "--set", "P_E=2000"], "computed with other gains (P_E)"),
    ]
    for argv, msg in bad:
        argv += ["--start", "gait", "--out", str(tmp_path / "bad")]
        assert main(["batch", "--hops", "1", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("mjhop batch: error: run 0 (v_d = ") and msg in err, err
    assert not (tmp_path / "bad").exists()
