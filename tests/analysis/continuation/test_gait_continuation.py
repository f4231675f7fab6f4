"""Continuation of the gait: overrides, the orbit at any setting, branches, scale-out.

Tolerances: the reference map is accurate to about 1e-12 (DOP853 at 1e-12); with Newton to
``TIGHT`` = 1e-11 the orbit is within TIGHT / (1 - max|mu|) ~ 1e-10 of the true one (max |mu|
~0.84 at case B), and the multipliers move by about |d mu / d x| times that, well below 1e-8.
MuJoCo against the reference: 0.02, the bound the cross-check tests of the README use (the
measured difference at the default gains is 4.2e-3 for case B).
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
import pytest

from mjhop.analysis.continuation.bifurcation import scan
from mjhop.analysis.continuation.branches import (
    Request,
    default_settings,
    orbit_at,
    run_requests,
)
from mjhop.analysis.continuation.chart import merge_column, on_grid, parse_axis
from mjhop.analysis.continuation.engine import branch, point_at
from mjhop.analysis.continuation.family import GaitFamily, Setting, build_map, parameter_path
from mjhop.analysis.floquet.monodromy import monodromy
from mjhop.analysis.floquet.multipliers import analyse, match
from mjhop.analysis.floquet.orbit import periodic_orbit
from mjhop.analysis.floquet.sweep import sweep
from mjhop.analysis.maps.poincare import X_A
from mjhop.params import (
    MODEL_XML,
    HopperParams,
    SettingError,
    load_model,
    parse_settings,
    patch_mjcf,
    patch_model,
)
from mjhop.pool import Workers, executor

TIGHT = 1e-11


def _nontrivial(fl: Any) -> np.ndarray:
    return np.array([m.mu for m in fl.multipliers if m.label in ("controlled", "internal")])


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("kB=1", "unknown parameter 'kB'"),
        ("k_B=0", "nonphysical k_B=0.0"),
        ("alpha12=3.5", "nonphysical alpha12=3.5"),
        ("P=-1", "nonphysical P=-1.0"),
        ("P_sigma=nan", "nonphysical P_sigma=nan"),
        ("D", "malformed --set 'D'"),
    ],
)
def test_bad_overrides_are_one_line_errors(item: str, message: str) -> None:
    with pytest.raises(SettingError, match=message) as exc:
        parse_settings([item])
    assert "\n" not in str(exc.value)


def test_patched_mjcf_compiles_to_the_patched_model() -> None:
    s = {"k_B": 700.0, "k_C": 1234.5, "alpha12": -0.9, "alpha23": 0.5123456789012345}
    text = patch_mjcf(MODEL_XML.read_bytes(), s)
    a = mujoco.MjModel.from_xml_string(text.decode())
    b = patch_model(load_model(), s)
    for name in ("jnt_stiffness", "qpos_spring", "body_mass", "body_inertia", "pair_solref"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    p = HopperParams.from_model(b)
    assert (p.k_B, p.k_C, p.alpha12, p.alpha23) == tuple(s.values())
    assert HopperParams.from_model(load_model()).k_B == 600.0  # the original is untouched


def _floquet(model: str, setting: Setting, x0: np.ndarray | None) -> tuple[np.ndarray, Any]:
    """The orbit (from x0; None: the standing drop, as ``floquet`` does) and its multipliers."""
    pmap = build_map(model, setting)
    orbit = periodic_orbit(pmap, x0, tol=TIGHT if model == "reference" else 1e-9, workers=1)
    method = "saltation" if model == "reference" else "fd"
    return orbit.x_hat, analyse(monodromy(pmap, orbit, method, workers=1))


def test_p_sigma_continuation_passes_through_the_floquet_orbit() -> None:
    base = Setting(0.0)
    x_known, fl_known = _floquet("reference", base, None)
    fam = GaitFamily("reference", parameter_path(base, "P_sigma"), x_known)
    settings = replace(default_settings(0.1, 0.3), tol=TIGHT)
    br = branch(fam, x_known[fam.idx], 0.1, 0.3, settings)
    assert br.end == "reached p = 0.3"
    i = next(k for k, pt in enumerate(br.points) if pt.p > 0.2)
    at = point_at(fam, br.points[i - 1], br.points[i], 0.2, settings)
    x = fam.embed(at.u)
    assert np.max(np.abs(np.delete(x - x_known, X_A))) <= 1e-8
    order, diff = match(at.ev.data.floquet.multipliers, fl_known.multipliers)
    assert diff <= 1e-8
    assert not scan(fam, br, settings)  # the gait stays stable from P_sigma 0.1 to 0.3


@pytest.mark.parametrize("override", [{"P_sigma": 0.1}, {"k_B": 700.0}])
def test_orbit_at_a_setting_by_continuation_agrees_between_models(
    override: dict[str, float],
) -> None:
    setting = Setting(0.0, override)
    mus, states = {}, {}
    for model in ("reference", "mujoco"):
        x, last, fam = orbit_at(model, setting)
        states[model] = x
        assert last.p == 1.0 and fam.path(1.0) == setting
        # the orbit found by the homotopy is one of the map built afresh at the setting
        x_fresh, fl = _floquet(model, setting, x)
        assert np.max(np.abs(np.delete(x_fresh - x, X_A))) <= 1e-7
        mus[model] = _nontrivial(fl)
    cost = np.abs(mus["reference"][:, None] - mus["mujoco"][None, :])
    assert cost.min(axis=1).max() <= 0.02
    # the override does move the multipliers (else the agreement would say nothing new)
    default = _nontrivial(_floquet("reference", Setting(0.0), states["reference"])[1])
    assert np.abs(np.sort_complex(default) - np.sort_complex(mus["reference"])).max() > 1e-3


def _without_seconds(reports: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("seconds", "cpu_seconds")} for r in reports]


def _sweep_rows(workers: Workers = 1) -> list[dict[str, Any]]:
    def map_at(v: float) -> Any:
        return build_map("reference", Setting(v))

    return [r.as_dict() for r in sweep(map_at, [0.0, 0.1], workers=workers)[0]]


def test_continuation_and_sweep_do_not_depend_on_workers_or_a_dask_cluster() -> None:
    distributed = pytest.importorskip("distributed")
    reqs = [
        Request("reference", "P_sigma", 0.15, p_to, Setting(0.0), default_settings(0.15, p_to))
        for p_to in (0.1, 0.25)
    ]
    here = run_requests(reqs)
    two = run_requests(reqs, workers=2)
    rows = _sweep_rows()
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask = run_requests(reqs, scheduler=cluster.scheduler_address)
        with executor(None, cluster.scheduler_address) as pool:
            rows_dask = _sweep_rows(pool)
    want = json.dumps(_without_seconds(here))
    assert json.dumps(_without_seconds(two)) == want
    assert json.dumps(_without_seconds(dask)) == want
    assert rows_dask == rows  # every stride of the finite differences ran on the cluster


def _analyse(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mjhop.analysis.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.parametrize(
    "args",
    [
        ("floquet", "--case", "B", "--set", "k_B=-3"),
        ("floquet", "--case", "B", "--set", "nope=1"),
        ("continue", "--param", "nope", "--from", "0", "--to", "1"),
        ("continue", "--param", "P", "--from", "1000", "--to", "1100", "--set", "P=900"),
        ("converge", "--set", "k_B=700"),
    ],
)
def test_bad_set_exits_2_with_one_line(args: tuple[str, ...]) -> None:
    proc = _analyse(*args)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_floquet_set_json_echoes_every_parameter() -> None:
    proc = _analyse("floquet", "--case", "B", "--model", "reference", "--set", "P_sigma=0.1",
                    "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    params = doc["parameters"]
    assert params["P_sigma"] == 0.1 and params["k_B"] == 600.0 and params["v_d"] == 0.0
    assert set(params) >= {"D_B", "P", "E0", "k_C", "alpha12", "alpha23"}


def test_the_doubled_family_has_the_squared_multipliers_on_the_orbit() -> None:
    """On a fixed point of P, P o P's DP is DP^2 (chain rule), so its multipliers are mu^2;
    both come from saltation DPs accurate to about 1e-8 (fd_vs_saltation of the README), so
    1e-6 is a 100x margin."""
    x, fl = _floquet("reference", Setting(0.0), None)
    fam = GaitFamily("reference", parameter_path(Setting(0.0), "v_d"), x)
    once = fam.evaluate(x[fam.idx], 0.0)
    twice = fam.doubled().evaluate(x[fam.idx], 0.0)
    assert np.max(np.abs(twice.residual)) <= 1e-9
    squared = np.sort_complex(once.multipliers**2)
    assert np.max(np.abs(np.sort_complex(twice.multipliers) - squared)) <= 1e-6
    labels = [m.label for m in twice.data.floquet.multipliers]
    assert labels.count("controlled") == 2  # the speed loop's pair keeps its label


@pytest.mark.parametrize("bad", ["v_d:0:1", "nope:0:1:3", "v_d:1:0:3", "v_d:0:1:1", "v_d:a:1:3"])
def test_chart_axis_errors(bad: str) -> None:
    with pytest.raises(ValueError):
        parse_axis(bad)


def test_a_chart_column_joins_its_two_halves_in_order_of_y() -> None:
    def part(ps: list[float], bif_p: list[float], end: str) -> dict[str, Any]:
        points = [{"p": p, "max_abs": 0.5 + p} for p in ps]
        bifs = [{"name": "flip", "p": p, "multiplier": None} for p in bif_p]
        return {"branches": [{"points": points, "bifurcations": bifs, "end": end}], "error": None}

    up = part([0.4, 0.6, 0.9], [0.7], "reached p = 0.9")
    down = part([0.4, 0.2, 0.1], [0.3], "reached p = 0.1")
    column, ends = merge_column([down, up])
    assert column is not None
    assert [q["p"] for q in column["points"]] == [0.1, 0.2, 0.4, 0.6, 0.9]
    assert [b["p"] for b in column["bifurcations"]] == [0.3, 0.7]
    assert ends == "reached p = 0.1; reached p = 0.9"
    assert np.allclose(on_grid(column["points"], np.array([0.15, 0.5, 1.0])), [0.65, 1.0, np.nan],
                       equal_nan=True)  # fmt: skip


@pytest.mark.parametrize(
    ("command", "runner"),
    [
        (["continue", "--param", "P_sigma", "--from", "0", "--to", "0.01"], "run_requests"),
        (["chart", "--x", "k_B:500:700:3", "--y", "P_sigma:0:0.01:3"], "chart"),
    ],
)
@pytest.mark.parametrize(("target", "v_d"), [(["--speed", "0.25"], 0.25), (["--case", "A"], 0.5)])
def test_continue_and_chart_run_at_the_speed_or_case_given(
    monkeypatch: pytest.MonkeyPatch, command: list[str], runner: str, target: list[str], v_d: float
) -> None:
    """``--case`` has a default (B); ``--speed`` must win over it, not be ignored."""
    from mjhop.analysis.cli import chart, continuation, main

    seen: list[float] = []

    def stop(*args: Any) -> Any:
        setting = args[0][0].base if runner == "run_requests" else args[3]
        seen.append(setting.v_d)
        raise KeyboardInterrupt  # the command stops here: exit status 130

    monkeypatch.setattr(continuation if runner == "run_requests" else chart, runner, stop)
    assert main([*command, *target]) == 130
    assert seen == [v_d]
