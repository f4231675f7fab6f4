"""The gains file: round trip, rejection of bad files, --gains on the command lines, the env and
the MCAP log (recorded, replayed)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from mjhop import runlog
from mjhop.analysis.cli import main as analyse_main
from mjhop.cli import main as mjhop_main
from mjhop.params import (
    GAIN_NAMES,
    GAIN_UNITS,
    Gains,
    GainsFileError,
    file_settings,
    load_gains,
)

#: Gains unlike the defaults in every field (and not round numbers), so that a field lost or
#: swapped on the way shows.
ODD = Gains(D_B=3.25, D_C=9.5, P=1013.7, D=61.3, P_Pi=0.0035, E0=688.1, P_E=9.7, P_r=101.3,
            D_r=19.1, P_sigma=0.17)  # fmt: skip


def test_round_trip_is_exact(tmp_path: Path) -> None:
    path = tmp_path / "g.json"
    ODD.write(path, note={"made_by": "test"})
    assert load_gains(path) == ODD  # floats through repr-exact JSON: equal bit for bit
    doc = json.loads(path.read_text())
    assert doc["units"] == GAIN_UNITS and set(doc["gains"]) == set(GAIN_NAMES)
    assert not list(tmp_path.glob(".*.part"))


def _doc() -> dict:
    return {"kind": "mjhop.gains", "version": 1, "units": dict(GAIN_UNITS),
            "gains": ODD.as_dict()}  # fmt: skip


def _bad(edit: str) -> dict:
    doc = _doc()
    if edit == "unknown gain":
        doc["gains"]["K_x"] = 1.0
    elif edit == "missing gain":
        del doc["gains"]["P_E"]
    elif edit == "negative gain":
        doc["gains"]["D_C"] = -1.0
    elif edit == "zero energy":
        doc["gains"]["E0"] = 0.0
    elif edit == "string value":
        doc["gains"]["P"] = "1000"
    elif edit == "bool value":
        doc["gains"]["P"] = True
    elif edit == "wrong unit":
        doc["units"]["P_Pi"] = "m"
    elif edit == "wrong kind":
        doc["kind"] = "mjhop.orbits"
    elif edit == "unknown key":
        doc["schedule"] = []
    return doc


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        ("unknown gain", "K_x"),
        ("missing gain", "P_E"),
        ("negative gain", "D_C=-1.0"),
        ("zero energy", "E0=0.0"),
        ("string value", "P='1000'"),
        ("bool value", "P=True"),
        ("wrong unit", "P_Pi"),
        ("wrong kind", "mjhop.orbits"),
        ("unknown key", "schedule"),
    ],
)
def test_bad_files_are_rejected_naming_the_value(tmp_path: Path, edit: str, named: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_bad(edit)))
    with pytest.raises(GainsFileError) as err:
        load_gains(path)
    message = str(err.value)
    assert named in message and str(path) in message and "\n" not in message


def test_not_json_and_missing_file(tmp_path: Path) -> None:
    (tmp_path / "x.json").write_text("{")
    with pytest.raises(GainsFileError, match="not JSON"):
        load_gains(tmp_path / "x.json")
    with pytest.raises(GainsFileError, match="cannot read"):
        load_gains(tmp_path / "none.json")


def test_a_failed_write_leaves_no_file(tmp_path: Path) -> None:
    path = tmp_path / "g.json"
    with pytest.raises(TypeError):
        ODD.write(path, note={"not json": object()})
    assert not list(tmp_path.iterdir())


def test_set_wins_over_the_file_and_axes_stay_free() -> None:
    merged = file_settings(ODD, {"P": 900.0})
    assert merged["P"] == 900.0 and merged["D_B"] == ODD.D_B and len(merged) == len(GAIN_NAMES)
    assert "P_sigma" not in file_settings(ODD, {}, free=("P_sigma",))
    assert file_settings(Gains(), {}) == {}  # the defaults: nothing to override


def test_cli_bad_gains_file_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_bad("negative gain")))
    with pytest.raises(SystemExit) as stop:
        mjhop_main(["run", "--gains", str(path), "--hops", "1"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "D_C=-1.0" in err[0], err  # no usage dump


def test_run_json_reports_the_file_gains_with_set_on_top(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "g.json"
    ODD.write(path)
    assert mjhop_main(["run", "--hops", "2", "--json", "--gains", str(path),
                       "--set", "P_sigma=0.25"]) == 0  # fmt: skip
    params = json.loads(capsys.readouterr().out)["parameters"]
    assert {k: params[k] for k in GAIN_NAMES} == ODD.with_(P_sigma=0.25).as_dict()


def test_mcap_records_the_file_gains_and_replay_honours_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, log = tmp_path / "g.json", tmp_path / "run.mcap"
    ODD.write(path)
    assert mjhop_main(["run", "--hops", "3", "--gains", str(path), "--out", str(log)]) == 0
    assert runlog.read_run(log).gains == ODD
    report = runlog.replay(log)
    assert report.match and report.logged == 3
    # the same run with the default gains differs: replay did use the logged gains
    default = tmp_path / "default.mcap"
    assert mjhop_main(["run", "--hops", "3", "--out", str(default)]) == 0
    a, b = runlog.read_run(log), runlog.read_run(default)
    assert a.gains != b.gains
    assert any(not np.array_equal(a.strides[k], b.strides[k]) for k in a.strides)


@pytest.mark.filterwarnings("ignore:ignoring .*orbits.json")  # the table is the defaults'
def test_env_takes_a_gains_file_or_gains(tmp_path: Path) -> None:
    path = tmp_path / "g.json"
    ODD.write(path)
    for gains in (path, str(path), ODD):
        env = gym.make("mjhop/Hopper-v0", gains=gains)
        assert env.unwrapped.gains == ODD and env.unwrapped.sim.gains == ODD
        env.close()


def test_analyse_floquet_parameters_echo_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "g.json"
    Gains().with_(P_sigma=0.17).write(path)
    code = analyse_main(["floquet", "--speed", "0", "--model", "reference", "--json",
                         "--gains", str(path), "--set", "P_sigma=0.18"])  # fmt: skip
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["parameters"]["P_sigma"] == 0.18


def test_batch_runs_start_from_the_file_gains() -> None:
    from mjhop.batch import make_grid

    specs = make_grid([0.0, 0.5], {"P_sigma": [0.1, 0.3]}, 2, base=ODD)
    assert [s.gains for s in specs] == [ODD.with_(P_sigma=v) for v in (0.1, 0.1, 0.3, 0.3)]
