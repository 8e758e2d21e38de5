"""The departure-angle trajectory family: a near-identity controller on a second-order unicycle.

For departure angle ``a`` the desired point leaves the robot's origin along the line at angle
``a`` with speed ``v``. The robot's nose point q = (x, y) + lambda R(th) e1 is steered onto it with
the feedback-linearising controller of the PiPS trajectory generator (lambda decays from lambda0
towards epsilon), with the robot's acceleration and speed limits applied. State per trajectory:
(x, y, th, v, w, lam, xd, yd) in metres, radians, m/s, rad/s.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from depthnav.config import RobotConfig, TrajectoryConfig

STATE_SIZE = 8


def angle_grid(max_angle: float, n: int) -> np.ndarray:
    """(n,) float64 angles evenly spaced over [-max_angle, max_angle], radians, ends included."""
    return np.linspace(-max_angle, max_angle, n)


def departure_angles(cfg: TrajectoryConfig) -> np.ndarray:
    """(n_angles,) float64 departure angles of the dataset's family, radians."""
    return angle_grid(cfg.max_angle, cfg.n_angles)


def initial_state(cfg: TrajectoryConfig, n: int) -> np.ndarray:
    """(n, 8) start states: at the origin, heading 0, speed ``initial_speed``, lambda0."""
    state = np.zeros((n, STATE_SIZE))
    state[:, 3] = cfg.initial_speed
    state[:, 5] = cfg.lambda0
    return state


def dynamics(state: np.ndarray, angles: np.ndarray, cfg: TrajectoryConfig,
             robot: RobotConfig) -> np.ndarray:
    """Time derivative of ``state`` (n, 8) for departure ``angles`` (n,), with saturation.

    The model's definition, vectorised; the tests integrate it as the reference for :func:`integrate`.

    Returns:
        (n, 8) derivatives. The commanded accelerations tau = (v', w') are clipped to the robot's
        acceleration limits, and at the speed limits only the decelerating sign is allowed.
    """
    x, y, th, v, w, lam, xd, yd = state.T
    c, s = np.cos(th), np.sin(th)
    lam_dot = -cfg.c_lambda * (lam - cfg.epsilon)
    # Nose point and its velocity: q' = R_lam (v, w) + lam' R e1, R_lam = [R e1, lam R e2].
    qx, qy = x + lam * c, y + lam * s
    qdx = v * c - lam * w * s + lam_dot * c
    qdy = v * s + lam * w * c + lam_dot * s
    xd_dot, yd_dot = cfg.speed * np.cos(angles), cfg.speed * np.sin(angles)
    ux = -cfg.c_p * (qx - xd) - cfg.c_d * (qdx - xd_dot)
    uy = -cfg.c_p * (qy - yd) - cfg.c_d * (qdy - yd_dot)
    # R_lam^-1 u, then subtract the drift so the nose point's acceleration equals u.
    a_v = c * ux + s * uy
    a_w = (-s * ux + c * uy) / lam
    tau_v = a_v + lam * w * w + cfg.c_lambda * lam_dot
    tau_w = a_w - (w * v + 2.0 * lam_dot * w) / lam
    tau_v = np.clip(tau_v, -robot.max_accel, robot.max_accel)
    tau_w = np.clip(tau_w, -robot.max_turn_accel, robot.max_turn_accel)
    tau_v = np.where((v >= robot.max_speed) & (tau_v > 0), 0.0, tau_v)
    tau_v = np.where((v <= -robot.max_speed) & (tau_v < 0), 0.0, tau_v)
    tau_w = np.where((w >= robot.max_turn_rate) & (tau_w > 0), 0.0, tau_w)
    tau_w = np.where((w <= -robot.max_turn_rate) & (tau_w < 0), 0.0, tau_w)
    return np.stack([v * c, v * s, w, tau_v, tau_w, lam_dot, xd_dot, yd_dot], axis=1)


def integrate(cfg: TrajectoryConfig, robot: RobotConfig, angles: np.ndarray | None = None,
              state0: np.ndarray | None = None) -> np.ndarray:
    """Integrate the trajectories with fixed-step RK4 and sample a pose every ``pose_dt``.

    The one integrator of depthnav: the dataset's labels and every planner's candidates come from
    it. It is compiled (numba) and evaluates :func:`dynamics`' arithmetic in the same order, one
    trajectory at a time: 5 candidates of 100 poses at a 0.05 s step take about 0.1 ms.

    Args:
        angles: (n,) departure angles, radians; default :func:`departure_angles`.
        state0: (n, 8) start states; default :func:`initial_state`.

    Returns:
        (n, n_poses, 8) states at t = 0, pose_dt, ..., horizon (n_poses = horizon / pose_dt + 1).
    """
    if angles is None:
        angles = departure_angles(cfg)
    angles = np.ascontiguousarray(angles, dtype=np.float64).reshape(-1)
    state = initial_state(cfg, len(angles)) if state0 is None else np.array(state0, dtype=np.float64)
    n_poses = int(round(cfg.horizon / cfg.pose_dt)) + 1
    substeps = int(round(cfg.pose_dt / cfg.integration_dt))
    params = np.array([cfg.c_lambda, cfg.epsilon, cfg.c_p, cfg.c_d, cfg.speed, robot.max_accel,
                       robot.max_turn_accel, robot.max_speed, robot.max_turn_rate])
    out = np.empty((len(angles), n_poses, STATE_SIZE))
    _rk4(np.ascontiguousarray(state.reshape(len(angles), STATE_SIZE)), angles, params, substeps,
         float(cfg.integration_dt), out)
    return out


@njit(cache=True, nogil=True, inline="always")
def _derivative(x: float, y: float, th: float, v: float, w: float, lam: float, xd: float, yd: float,
                xd_dot: float, yd_dot: float, p: np.ndarray) -> tuple[float, float, float, float, float, float,
                                                                   float, float]:  # pragma: no cover
    """:func:`dynamics` for one state (x, y, th, v, w, lam, xd, yd): its 8 derivatives, the
    desired point moving at (xd_dot, yd_dot) m/s; ``p`` holds (c_lambda, epsilon, c_p, c_d,
    speed, max_accel, max_turn_accel, max_speed, max_turn_rate). Scalars in and out, so the
    state stays in registers."""
    c_lambda, eps, c_p, c_d = p[0], p[1], p[2], p[3]
    c, sn = math.cos(th), math.sin(th)
    lam_dot = -c_lambda * (lam - eps)
    qx, qy = x + lam * c, y + lam * sn
    qdx = v * c - lam * w * sn + lam_dot * c
    qdy = v * sn + lam * w * c + lam_dot * sn
    ux = -c_p * (qx - xd) - c_d * (qdx - xd_dot)
    uy = -c_p * (qy - yd) - c_d * (qdy - yd_dot)
    a_v = c * ux + sn * uy
    a_w = (-sn * ux + c * uy) / lam
    tau_v = a_v + lam * w * w + c_lambda * lam_dot
    tau_w = a_w - (w * v + 2.0 * lam_dot * w) / lam
    tau_v = min(max(tau_v, -p[5]), p[5])
    tau_w = min(max(tau_w, -p[6]), p[6])
    if (v >= p[7] and tau_v > 0) or (v <= -p[7] and tau_v < 0):
        tau_v = 0.0
    if (w >= p[8] and tau_w > 0) or (w <= -p[8] and tau_w < 0):
        tau_w = 0.0
    return v * c, v * sn, w, tau_v, tau_w, lam_dot, xd_dot, yd_dot


@njit(cache=True, nogil=True)
def _rk4(state0: np.ndarray, angles: np.ndarray, p: np.ndarray, substeps: int, h: float,
         out: np.ndarray) -> None:  # pragma: no cover
    """Fill ``out`` (n, n_poses, 8) from ``state0`` (n, 8), ``substeps`` RK4 steps of ``h`` s apart.

    Each stage is s + (h / 2) k (or h k), and the step s + h / 6 (k1 + 2 k2 + 2 k3 + k4), per
    component in that order; the state and the stages are scalars."""
    half = 0.5 * h
    sixth = h / 6.0
    for i in range(angles.shape[0]):
        xd_dot, yd_dot = p[4] * math.cos(angles[i]), p[4] * math.sin(angles[i])
        s0, s1, s2, s3, s4, s5, s6, s7 = (state0[i, 0], state0[i, 1], state0[i, 2], state0[i, 3],
                                          state0[i, 4], state0[i, 5], state0[i, 6], state0[i, 7])
        out[i, 0] = state0[i]
        for k in range(1, out.shape[1]):
            for _ in range(substeps):
                a0, a1, a2, a3, a4, a5, a6, a7 = _derivative(s0, s1, s2, s3, s4, s5, s6, s7, xd_dot, yd_dot, p)
                b0, b1, b2, b3, b4, b5, b6, b7 = _derivative(
                    s0 + half * a0, s1 + half * a1, s2 + half * a2, s3 + half * a3, s4 + half * a4,
                    s5 + half * a5, s6 + half * a6, s7 + half * a7, xd_dot, yd_dot, p)
                c0, c1, c2, c3, c4, c5, c6, c7 = _derivative(
                    s0 + half * b0, s1 + half * b1, s2 + half * b2, s3 + half * b3, s4 + half * b4,
                    s5 + half * b5, s6 + half * b6, s7 + half * b7, xd_dot, yd_dot, p)
                d0, d1, d2, d3, d4, d5, d6, d7 = _derivative(
                    s0 + h * c0, s1 + h * c1, s2 + h * c2, s3 + h * c3, s4 + h * c4,
                    s5 + h * c5, s6 + h * c6, s7 + h * c7, xd_dot, yd_dot, p)
                s0 = s0 + sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
                s1 = s1 + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                s2 = s2 + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
                s3 = s3 + sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
                s4 = s4 + sixth * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
                s5 = s5 + sixth * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
                s6 = s6 + sixth * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
                s7 = s7 + sixth * (a7 + 2.0 * b7 + 2.0 * c7 + d7)
            o = out[i, k]
            o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7] = s0, s1, s2, s3, s4, s5, s6, s7


def trajectory_poses(cfg: TrajectoryConfig, robot: RobotConfig) -> np.ndarray:
    """(n_angles, n_poses, 3) poses (x, y, heading) of the departure-angle family, metres/radians."""
    return integrate(cfg, robot)[..., :3]


def pose_times(cfg: TrajectoryConfig) -> np.ndarray:
    """(n_poses,) times of the stored poses, seconds."""
    return np.arange(int(round(cfg.horizon / cfg.pose_dt)) + 1) * cfg.pose_dt
