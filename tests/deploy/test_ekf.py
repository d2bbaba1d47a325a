"""The box EKF equals filterpy's KalmanFilter with the same matrices, and its noise model behaves."""
from __future__ import annotations

import numpy as np
import pytest

from dsops.deploy.ekf import H, BoxEKF, EKFConfig, transition

filterpy = pytest.importorskip("filterpy.kalman")


@pytest.mark.parametrize("fixed,sv", [(True, False), (False, False), (False, True)])
def test_equals_filterpy_to_1e9(fixed, sv):
    rng = np.random.default_rng(0)
    cfg = EKFConfig(size_velocity=sv)
    z0 = np.array([100.0, 80.0, 40.0, 20.0])
    ekf = BoxEKF(z0, cfg, Q=np.diag([1, 1, 4, 4, 0.5, 0.5]) if fixed else None,
                 R=np.diag([4.0, 4.0, 2.0, 2.0]) if fixed else None)
    n = 8 if sv else 6
    kf = filterpy.KalmanFilter(dim_x=n, dim_z=4)
    kf.x = ekf.x.copy()
    kf.P = ekf.P.copy()
    kf.H = ekf.H.copy()
    assert sv or np.array_equal(kf.H, H)  # the paper's H
    t = 0.0
    truth = z0.copy()
    for step in range(200):
        dt = float(rng.choice([1 / 30, 2 / 30, 1 / 25, 0.1]))  # irregular / dropped frames
        t += dt
        truth = truth + np.array([30.0, -10.0, 0.5, 0.25]) * dt
        kf.F = transition(dt, sv)
        kf.Q = ekf.Q_fixed if fixed else cfg.process_noise(dt, float(ekf.x[4]))
        kf.predict()
        ekf.predict(dt)
        if step % 7 != 3:  # some misses: predict only
            z = truth + rng.normal(0, 2.0, 4)
            kf.R = ekf.R_fixed if fixed else cfg.measurement_noise(float(ekf.x[4]))
            kf.update(z)
            ekf.update(z)
        np.testing.assert_allclose(ekf.x, kf.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ekf.P, kf.P, rtol=0, atol=1e-9)


def test_constant_velocity_is_learned_and_coasts():
    ekf = BoxEKF([0.0, 0.0, 20.0, 10.0])
    for k in range(1, 60):
        ekf.predict(0.1)
        ekf.update([5.0 * k * 0.1 * 10, 0.0, 20.0, 10.0])  # 50 px/s along x
    assert ekf.x[2] == pytest.approx(50.0, rel=0.02)
    x_before = ekf.x[0]
    ekf.predict(0.5)  # coast half a second without a detection
    assert ekf.x[0] - x_before == pytest.approx(25.0, rel=0.03)


def test_noise_scales_with_box_and_has_floors():
    cfg = EKFConfig()
    assert cfg.measurement_noise(100.0)[0, 0] == pytest.approx((cfg.r_pos * 100) ** 2)
    assert cfg.measurement_noise(1.0)[0, 0] == pytest.approx(cfg.r_min_px ** 2)
    Q = cfg.process_noise(0.1, 50.0)
    assert np.allclose(Q, Q.T) and np.all(np.linalg.eigvalsh(Q) >= -1e-12)
    assert Q[0, 2] > 0 and Q[0, 4] == 0
