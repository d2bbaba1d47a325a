"""The box EKF equals filterpy's KalmanFilter run with the paper's matrices written out here, independently of
dsops (state [cx, cy, vx, vy, w, h], constant velocity, observation [cx, cy, w, h]), and its noise model behaves."""
from __future__ import annotations

import numpy as np
import pytest

from dsops.deploy.ekf import H, BoxEKF, EKFConfig, transition

filterpy = pytest.importorskip("filterpy.kalman")
from filterpy.common import Q_discrete_white_noise  # noqa: E402  (after the importorskip)


def paper_F(dt: float, sv: bool) -> np.ndarray:
    """cx' = cx + vx dt, cy' = cy + vy dt, v' = v, w' = w, h' = h (with sv: w' = w + vw dt, h' = h + vh dt)."""
    if not sv:
        return np.array([[1, 0, dt, 0, 0, 0],
                         [0, 1, 0, dt, 0, 0],
                         [0, 0, 1, 0, 0, 0],
                         [0, 0, 0, 1, 0, 0],
                         [0, 0, 0, 0, 1, 0],
                         [0, 0, 0, 0, 0, 1]], dtype=float)
    return np.array([[1, 0, dt, 0, 0, 0, 0, 0],
                     [0, 1, 0, dt, 0, 0, 0, 0],
                     [0, 0, 1, 0, 0, 0, 0, 0],
                     [0, 0, 0, 1, 0, 0, 0, 0],
                     [0, 0, 0, 0, 1, 0, dt, 0],
                     [0, 0, 0, 0, 0, 1, 0, dt],
                     [0, 0, 0, 0, 0, 0, 1, 0],
                     [0, 0, 0, 0, 0, 0, 0, 1]], dtype=float)


def paper_H(sv: bool) -> np.ndarray:
    """z = [cx, cy, w, h]: rows pick states 0, 1, 4, 5."""
    out = np.zeros((4, 8 if sv else 6))
    out[0, 0] = out[1, 1] = out[2, 4] = out[3, 5] = 1.0
    return out


def paper_Q(cfg: EKFConfig, dt: float, w: float) -> np.ndarray:
    """filterpy's discrete white-noise acceleration on (cx, vx) and (cy, vy) with std q_acc * w; w, h a random
    walk of std q_size * w (sv: white-noise acceleration of std q_size_acc * w on (w, vw), (h, vh))."""
    s = max(w, cfg.q_min_px)
    n = 8 if cfg.size_velocity else 6
    Q = np.zeros((n, n))
    pairs = [((0, 2), cfg.q_acc), ((1, 3), cfg.q_acc)]
    if cfg.size_velocity:
        pairs += [((4, 6), cfg.q_size_acc), ((5, 7), cfg.q_size_acc)]
    else:
        Q[4, 4] = Q[5, 5] = (cfg.q_size * s) ** 2 * dt
    for (p, v), std in pairs:
        block = Q_discrete_white_noise(dim=2, dt=dt, var=(std * s) ** 2)
        Q[p, p], Q[p, v], Q[v, p], Q[v, v] = block[0, 0], block[0, 1], block[1, 0], block[1, 1]
    return Q


def paper_R(cfg: EKFConfig, w: float) -> np.ndarray:
    pos, size = max(cfg.r_pos * w, cfg.r_min_px), max(cfg.r_size * w, cfg.r_min_px)
    return np.diag([pos ** 2, pos ** 2, size ** 2, size ** 2])


@pytest.mark.parametrize("sv", [False, True])
def test_the_matrices_are_the_papers(sv):
    cfg = EKFConfig(size_velocity=sv)
    assert np.array_equal(H, paper_H(False)) and np.array_equal(BoxEKF([0, 0, 10, 5], cfg).H, paper_H(sv))
    for dt in (1 / 30, 0.1, 0.37):
        assert np.array_equal(transition(dt, sv), paper_F(dt, sv))
        for w in (0.2, 12.0, 85.0):
            np.testing.assert_allclose(cfg.process_noise(dt, w), paper_Q(cfg, dt, w), rtol=1e-12, atol=0)
            np.testing.assert_allclose(cfg.measurement_noise(w), paper_R(cfg, w), rtol=1e-12, atol=0)


@pytest.mark.parametrize("fixed,sv", [(True, False), (False, False), (False, True)])
def test_equals_filterpy_to_1e9(fixed, sv):
    rng = np.random.default_rng(0)
    cfg = EKFConfig(size_velocity=sv)
    z0 = np.array([100.0, 80.0, 40.0, 20.0])
    Q_fixed, R_fixed = np.diag([1, 1, 4, 4, 0.5, 0.5]), np.diag([4.0, 4.0, 2.0, 2.0])
    ekf = BoxEKF(z0, cfg, Q=Q_fixed if fixed else None, R=R_fixed if fixed else None)
    n = 8 if sv else 6
    kf = filterpy.KalmanFilter(dim_x=n, dim_z=4)
    kf.x = ekf.x.copy()      # the initial state and covariance are a choice, not the model: shared
    kf.P = ekf.P.copy()
    kf.H = paper_H(sv)
    t = 0.0
    truth = z0.copy()
    for step in range(200):
        dt = float(rng.choice([1 / 30, 2 / 30, 1 / 25, 0.1]))  # irregular / dropped frames
        t += dt
        truth = truth + np.array([30.0, -10.0, 0.5, 0.25]) * dt
        kf.F = paper_F(dt, sv)
        kf.Q = Q_fixed if fixed else paper_Q(cfg, dt, float(kf.x[4]))   # scale from filterpy's own state
        kf.predict()
        ekf.predict(dt)
        if step % 7 != 3:  # some misses: predict only
            z = truth + rng.normal(0, 2.0, 4)
            kf.R = R_fixed if fixed else paper_R(cfg, float(kf.x[4]))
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
