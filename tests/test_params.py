"""HopperParams come from the MJCF and are validated; bad models fail with a clear error."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from margins import EPS, assert_within

from mjhop.params import (
    CASES,
    DROP_KEY,
    MODEL_XML,
    Gains,
    HopperParams,
    ModelError,
    com_offset_x,
    get_case,
    load_model,
    standing_drop,
)


def test_params_are_the_papers_parameter_set() -> None:
    p = HopperParams.from_model(load_model())
    assert (p.m1, p.m2, p.m3, p.m_r) == (1.0, 3.3, 7.0, 58.7)
    assert (p.l1, p.l2, p.l3) == (0.2, 0.43, 0.43)
    for m, l, c, J in (
        (p.m1, p.l1, p.c1, p.J1),
        (p.m2, p.l2, p.c2, p.J2),
        (p.m3, p.l3, p.c3, p.J3),
    ):
        # derived: the MJCF's decimals against <= 3 roundings of the same numbers, no libm or
        # BLAS: within 2 eps (measured <= 1.2 eps; the tolerances are 4.5 eps and 45 eps)
        assert_within(abs(c - l / 2), 1e-15 * l / 2, "c")  # homogeneous rod: CoM at mid-segment
        assert_within(abs(J - m * l * l / 12), 1e-14 * m * l * l / 12, "J")  # and m l^2 / 12
    assert p.J_r == 5.0 and p.k_B == 600.0 and p.k_C == 1500.0
    # derived: springref is written as repr(radians(angle)), so at most one rounding apart
    assert_within(abs(p.alpha12 - math.radians(-60)), 1e-15 * math.radians(60), "alpha12")
    assert_within(abs(p.alpha23 - math.radians(25)), 1e-15 * math.radians(25), "alpha23")
    assert p.g == 9.81


def test_standing_drop_puts_the_com_over_the_origin_and_E0_is_20_J_above_it() -> None:
    import mujoco

    model = load_model()
    p = HopperParams.from_model(model)
    x = standing_drop(p)
    d = mujoco.MjData(model)
    d.qpos[:] = x[:6]
    mujoco.mj_forward(model, d)
    # derived: x_G is a mass-weighted mean of body positions, each a chain of <= 4 rotated
    # segments (a few roundings each, at most l1 + l2 + l3 long): 8 eps (l1 + l2 + l3)
    # (measured 0.26 eps (l1 + l2 + l3); cos/sin come from this machine's libm)
    assert_within(abs(d.subtree_com[1, 0]), 8 * EPS * (p.l1 + p.l2 + p.l3), "x_G")
    # standing_drop places x_A with com_offset_x itself: the same operations, equal
    assert_within(abs(com_offset_x(p, x[:6]) + x[0]), 1e-15 * abs(x[0]), "x_A")
    assert Gains().E0 == pytest.approx(d.energy[0] + d.energy[1] + 20.0, abs=1e-4)


def test_the_standing_drop_is_the_mjcf_keyframe() -> None:
    """The keyframe holds the whole pose: z_A = 0.05 m and th1 = 129 deg as decimal numbers,
    the springs at their rest angles and x_A with x_G = 0, bit for bit what standing_drop
    computes (the same strings, and x_A printed with repr)."""
    model = load_model()
    key = model.key(DROP_KEY).qpos
    x = standing_drop(HopperParams.from_model(model))
    assert key[1] == 0.05 and key[2] == math.radians(129.0)
    assert key.tolist() == x[:6].tolist() and not np.any(x[6:])


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = MODEL_XML.read_text()
    assert old in text
    path = tmp_path / "variant.xml"
    path.write_text(text.replace(old, new))
    return path


def test_nonphysical_parameter_names_field_and_value(tmp_path: Path) -> None:
    path = _variant(tmp_path, 'stiffness="600"', 'stiffness="-600"')
    with pytest.raises(ModelError, match=r"k_B=-600\.0"):
        HopperParams.from_model(load_model(path))


def test_missing_joint_is_named(tmp_path: Path) -> None:
    path = _variant(tmp_path, '"th_r"', '"wheel_angle"')
    with pytest.raises(ModelError, match="joint 'th_r'"):
        load_model(path)


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="not found"):
        load_model(tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body>")
    with pytest.raises(ModelError, match="malformed MJCF"):
        load_model(bad)


def test_gains_and_cases_reject_bad_names_and_values() -> None:
    with pytest.raises(ValueError, match="unknown gain"):
        Gains().with_(P_sigmaa=0.1)
    with pytest.raises(ValueError, match="P_E=nan"):
        Gains(P_E=float("nan"))
    assert Gains().with_(P_sigma=0.1).P_sigma == 0.1
    with pytest.raises(ValueError, match="unknown case 'D'"):
        get_case("D")
    assert [CASES[c].v_d for c in "ABC"] == [0.5, 0.0, -0.3]


_BAD_MODELS = {
    "mass_nan": ('mass="1.0"', 'mass="nan"', "MuJoCo warns: XML contains a 'NaN'|mjMINVAL"),
    "mass_huge": ('mass="1.0"', 'mass="1e300"', "Inertia matrix|mass 1e\\+300"),
    "timestep_nan": ('timestep="1e-4"', 'timestep="nan"', "'NaN'|timestep=nan"),
    "timestep_0": ('timestep="1e-4"', 'timestep="0"', r"timestep=0.0 s must be within 1e-07"),
}


@pytest.mark.parametrize("case", list(_BAD_MODELS))
def test_a_bad_model_is_one_line_without_mujoco_text(
    case: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    """Issue 23, findings 6 and 10: NaN or huge masses and a NaN or zero time step are one
    ModelError line in run, batch and the env; MuJoCo prints nothing (its compile is inside the
    warning capture) and writes no MUJOCO_LOG.TXT into the working directory."""
    import re

    from mjhop.cli import main
    from mjhop.env import HopperEnv

    old, new, message = _BAD_MODELS[case]
    xml = tmp_path / f"{case}.xml"
    text = MODEL_XML.read_text()
    assert old in text
    xml.write_text(text.replace(old, new, 1))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ModelError, match=message):
        load_model(xml)
    with pytest.raises(ModelError, match=message):
        HopperEnv(xml_file=str(xml)).reset(seed=0)
    capfd.readouterr()
    for argv in (
        ["run", "--hops", "1", "--xml", str(xml)],
        ["run", "--hops", "1", "--xml", str(xml), "--out", "x.mcap"],
        ["batch", "--speeds", "0", "--hops", "1", "--xml", str(xml), "--out", "b"],
    ):
        assert main(argv) == 2
        out, err = capfd.readouterr()
        assert out == "" and err.count("\n") == 1 and re.search(message, err), (argv, out, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == [xml.name]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('{"kind": "mjhop.gains", "version": 1, "gains": {"P": 1' + "0" * 400 + "}}",
         "(401 digits) is not a finite double"),
        ("[" * 100_000 + "]" * 100_000, "nested too deep"),
        ('{"kind": "mjhop.gains", "version": true}', "kind/version 'mjhop.gains'/True"),
    ],
)  # fmt: skip
def test_a_hostile_gains_file_is_one_line(text: str, needle: str, tmp_path: Path) -> None:
    """Issue 23, findings 10 and 11: a huge integer, deep nesting, "version": true."""
    from mjhop.params import GainsFileError
    from mjhop.schedule import load_gains_file

    path = tmp_path / "g.json"
    path.write_text(text)
    with pytest.raises(GainsFileError) as exc:
        load_gains_file(path)
    assert needle in str(exc.value) and "\n" not in str(exc.value)
