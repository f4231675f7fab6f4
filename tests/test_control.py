"""The control law (11)-(17), (18)-(22): complex-step differentiable, callback hygiene."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from margins import assert_within

from mjhop.control import (
    ControlCallback,
    K_v_update,
    Phase,
    flight_torques,
    sigma,
    stance_torques,
)
from mjhop.params import Gains, HopperParams, load_model, standing_drop

G = Gains()


def test_flight_law_complex_step_matches_hand_jacobian() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=8)
    h = 1e-30
    # d(M_B, M_C, M_D)/d(th12dot, th23dot, x_A, xdot_A, x_G, xdot_G, Pi_A, K_v), eqs. (11)-(14)
    expected = np.array(
        [
            [-G.D_B, 0, 0, 0, 0, 0, 0, 0],
            [0, -G.D_C, 0, 0, 0, 0, 0, 0],
            [0, 0, G.P, G.D, -G.P, -G.D, -G.P * G.P_Pi, G.P],
        ]
    )
    for j in range(8):
        z = x.astype(complex)
        z[j] += 1j * h
        col = np.array([t.imag / h for t in flight_torques(G, *z)])
        # derived: the imaginary part is h times a sum of <= 3 gain products, so within a few
        # eps of the hand value; 1e-14 (1 + |d torque|) is >= 45 eps (measured: equal)
        err = np.abs(col - expected[:, j]) / (1e-14 * (1 + np.abs(expected[:, j])))
        assert_within(err.max(), 1.0, "d torque / (1e-14 (1 + |d torque|))")


def test_stance_law_drives_both_joints_to_extension_below_E0() -> None:
    th12, th23 = -0.9, 0.5  # working posture: ankle negative, knee positive
    M_B, M_C, M_D = stance_torques(G, th12, th23, 0.1, -0.2, G.E0 - 5.0)
    # Both torques push their angle towards 0, the straight joint: extension (th * M < 0).
    assert M_B * th12 < 0 and M_C * th23 < 0
    assert M_D == pytest.approx(-G.P_r * 0.1 + G.D_r * 0.2)
    h = 1e-30
    dE = stance_torques(G, th12, th23, 0.1, -0.2, complex(G.E0 - 5.0, h))
    assert [t.imag / h for t in dE] == pytest.approx([-G.P_E, G.P_E, 0.0])


def test_speed_loop_eqs_18_22() -> None:
    s = sigma(1.3, 1.0, 0.5, 0.4)
    assert s == pytest.approx(0.1)
    assert K_v_update(0.05, s, 0.2) == pytest.approx(0.05 - 0.02)


def test_global_callback_is_restored_and_never_changes_phase_or_K_v() -> None:
    model = load_model()
    data = mujoco.MjData(model)
    data.qpos[:] = standing_drop(HopperParams.from_model(model))[:6]
    cb = ControlCallback(G, Phase.FLIGHT, K_v=0.01)

    def previous(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        d.ctrl[:] = 0.0

    mujoco.set_mjcb_control(previous)
    try:
        with cb.installed():
            assert mujoco.get_mjcb_control() is cb
            for _ in range(20):
                mujoco.mj_step(model, data)
                mujoco.mj_forward(model, data)
            assert cb.phase is Phase.FLIGHT and cb.K_v == 0.01
            ctrl_cb = data.ctrl.copy()
        assert mujoco.get_mjcb_control() is previous
    finally:
        mujoco.set_mjcb_control(None)
    # The same 20 steps with the law between mj_step1 and mj_step2 give the same state.
    twin = mujoco.MjData(model)
    twin.qpos[:] = standing_drop(HopperParams.from_model(model))[:6]
    for _ in range(20):
        mujoco.mj_step1(model, twin)
        cb(model, twin)
        mujoco.mj_step2(model, twin)
    mujoco.mj_forward(model, twin)
    np.testing.assert_array_equal(twin.qvel, data.qvel)
    assert np.any(ctrl_cb != 0)
