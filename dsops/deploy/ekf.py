"""The ADG-YOLO paper's box filter: state x = [cx, cy, vx, vy, w, h], constant velocity, observation [cx, cy, w, h].

    predict:  x = F x,              P = F P F^T + Q          F = I6 with F[0,2] = F[1,3] = dt
    update:   y = z - H x,          S = H P H^T + R,          K = P H^T S^-1
              x = x + K y,          P = (I - K H) P (I - K H)^T + K R K^T   (Joseph form: the same P as
                                                                            (I - K H) P, kept symmetric)
    H picks cx, cy, w, h: H = [[1,0,0,0,0,0], [0,1,0,0,0,0], [0,0,0,0,1,0], [0,0,0,0,0,1]].

The model is linear, so the EKF's Jacobians are F and H themselves. dt comes from the frame timestamps, so dropped
or irregular frames are handled. Noise is scale-aware by default (detector noise grows with the box): with w the
current filtered width (px),
    R = diag(r_pos w, r_pos w, r_size w, r_size w)^2                    (floors: r_min_px)
    Q = discrete white-noise acceleration of std q_acc w (px/s^2) on (cx, vx) and (cy, vy),
        random walk of std q_size w (px/s^(1/2)) on w and h.
Defaults were tuned on synthetic sequences (benchmarks/tracking.py); fixed matrices can be passed instead.

Extension (``size_velocity=True``, off by default so the default is the paper's filter): the state gains
[vw, vh] and w, h follow the same constant-velocity model as the centre. A drone flying along the optical axis
changes its width steadily (w = W f / (D s)); the paper's random-walk size lags behind that ramp, which biases
the range; with a size velocity the lag vanishes (benchmarks/ranging.py reports both).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

H = np.array([[1, 0, 0, 0, 0, 0],
              [0, 1, 0, 0, 0, 0],
              [0, 0, 0, 0, 1, 0],
              [0, 0, 0, 0, 0, 1]], dtype=np.float64)


H8 = np.zeros((4, 8))
H8[:, :6] = H


def transition(dt: float, size_velocity: bool = False) -> np.ndarray:
    F = np.eye(8 if size_velocity else 6)
    F[0, 2] = F[1, 3] = dt
    if size_velocity:
        F[4, 6] = F[5, 7] = dt
    return F


@dataclass(frozen=True)
class EKFConfig:
    # Defaults tuned by grid search (q_acc 0.5-8, r 0.04-0.08: benchmarks/tracking.py --tune; q_size 0.15-1:
    # benchmarks/ranging.py) on simulated 30 fps flights with 3-5 % box noise and 10-15 % missed frames.
    r_pos: float = 0.06      # measurement std of cx, cy as a fraction of the box width
    r_size: float = 0.06     # measurement std of w, h as a fraction of the box width
    r_min_px: float = 0.5    # floor of every measurement std, px
    q_acc: float = 4.0       # acceleration std, box widths / s^2
    q_size: float = 0.3      # size random-walk std, box widths / s^(1/2) (0.15-1.0 on benchmarks/ranging.py)
    q_min_px: float = 1.0    # floor of the scale used for Q, px
    init_vel_std: float = 3.0  # initial velocity std, box widths / s
    size_velocity: bool = False  # extension: constant-velocity w, h (state [cx, cy, vx, vy, w, h, vw, vh])
    q_size_acc: float = 3.0      # with size_velocity: size acceleration std, box widths / s^2 (tuned: 0.1-3)

    def measurement_noise(self, w: float) -> np.ndarray:
        sp = max(self.r_pos * w, self.r_min_px)
        ss = max(self.r_size * w, self.r_min_px)
        return np.diag([sp * sp, sp * sp, ss * ss, ss * ss])

    def process_noise(self, dt: float, w: float) -> np.ndarray:
        s = max(w, self.q_min_px)
        qa = (self.q_acc * s) ** 2
        qs = (self.q_size * s) ** 2
        n = 8 if self.size_velocity else 6
        Q = np.zeros((n, n))
        wna = np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])  # white-noise acceleration
        for p, v in ((0, 2), (1, 3)):
            Q[np.ix_([p, v], [p, v])] = qa * wna
        if self.size_velocity:
            qsa = (self.q_size_acc * s) ** 2
            for p, v in ((4, 6), (5, 7)):
                Q[np.ix_([p, v], [p, v])] = qsa * wna
        else:
            Q[4, 4] = Q[5, 5] = qs * dt
        return Q

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class BoxEKF:
    """One target's filter. ``Q``/``R`` fixed matrices override the scale-aware defaults of ``config``."""

    def __init__(self, z0, config: EKFConfig = EKFConfig(), *, Q: np.ndarray | None = None,
                 R: np.ndarray | None = None, P0: np.ndarray | None = None):
        z0 = np.asarray(z0, dtype=np.float64)
        self.cfg, self.Q_fixed, self.R_fixed = config, Q, R
        self.sv = config.size_velocity
        self.H = H8 if self.sv else H
        self.x = np.array([z0[0], z0[1], 0.0, 0.0, z0[2], z0[3]] + ([0.0, 0.0] if self.sv else []))
        if P0 is None:
            r = np.diag(self._R())
            v = (config.init_vel_std * max(z0[2], config.q_min_px)) ** 2
            P0 = np.diag([r[0], r[1], v, v, r[2], r[3]] + ([v / 4, v / 4] if self.sv else []))
        self.P = np.array(P0, dtype=np.float64)

    def _R(self) -> np.ndarray:
        return self.R_fixed if self.R_fixed is not None else self.cfg.measurement_noise(float(self.x[4]))

    def _Q(self, dt: float) -> np.ndarray:
        return self.Q_fixed if self.Q_fixed is not None else self.cfg.process_noise(dt, float(self.x[4]))

    def predict(self, dt: float) -> np.ndarray:
        F = transition(dt, self.sv)
        Q = self._Q(dt)
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q
        return self.x

    def innovation(self, z) -> tuple[np.ndarray, np.ndarray]:
        """(y, S) for a candidate measurement, without changing the state (used for gating)."""
        y = np.asarray(z, dtype=np.float64) - self.H @ self.x
        S = self.H @ self.P @ self.H.T + self._R()
        return y, S

    def mahalanobis2(self, z) -> float:
        y, S = self.innovation(z)
        return float(y @ np.linalg.solve(S, y))

    def update(self, z, *, size: bool = True, noise_scale: float = 1.0) -> np.ndarray:
        """Fold in a measured box z = [cx, cy, w, h]; ``size=False`` uses only its centre (a box whose extent is not
        its target's: merged with or cut by another target's), so w, h (and their velocity) keep their prediction;
        ``noise_scale`` multiplies the measurement std (a centre less certain than the detector's usual)."""
        rows = slice(None) if size else slice(0, 2)
        R = self._R()[rows, rows] * noise_scale ** 2
        Hm = self.H[rows]
        y = np.asarray(z, dtype=np.float64)[rows] - Hm @ self.x
        PHt = self.P @ Hm.T
        S = Hm @ PHt + R
        K = PHt @ np.linalg.inv(S)
        self.x = self.x + K @ y
        I_KH = np.eye(len(self.x)) - K @ Hm
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T
        return self.x

    @property
    def box_cxcywh(self) -> np.ndarray:
        return self.x[[0, 1, 4, 5]].copy()

    @property
    def xyxy(self) -> np.ndarray:
        return _state_xyxy(self.x)

    def predicted_xyxy(self, dt: float) -> np.ndarray:
        """The box the filter predicts ``dt`` seconds ahead, leaving its state as it is."""
        return _state_xyxy(transition(dt, self.sv) @ self.x)


def _state_xyxy(x: np.ndarray) -> np.ndarray:
    cx, cy, w, h = x[[0, 1, 4, 5]]
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


def xyxy_to_z(xyxy) -> np.ndarray:
    x1, y1, x2, y2 = (float(v) for v in xyxy)
    return np.array([(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1])
