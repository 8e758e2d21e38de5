"""The departure-angle trajectory family: a near-identity controller on a second-order unicycle.

For departure angle ``a`` the desired point leaves the robot's origin along the line at angle
``a`` with speed ``v``. The robot's nose point q = (x, y) + lambda R(th) e1 is steered onto it with
the feedback-linearising controller of the PiPS trajectory generator (lambda decays from lambda0
towards epsilon), with the robot's acceleration and speed limits applied. State per trajectory:
(x, y, th, v, w, lam, xd, yd) in metres, radians, m/s, rad/s.
"""

from __future__ import annotations

import numpy as np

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

    Args:
        angles: (n,) departure angles, radians; default :func:`departure_angles`.
        state0: (n, 8) start states; default :func:`initial_state`.

    Returns:
        (n, n_poses, 8) states at t = 0, pose_dt, ..., horizon (n_poses = horizon / pose_dt + 1).
    """
    if angles is None:
        angles = departure_angles(cfg)
    angles = np.asarray(angles, dtype=np.float64)
    state = initial_state(cfg, len(angles)) if state0 is None else np.array(state0, dtype=np.float64)
    n_poses = int(round(cfg.horizon / cfg.pose_dt)) + 1
    substeps = int(round(cfg.pose_dt / cfg.integration_dt))
    h = cfg.integration_dt
    out = np.empty((len(angles), n_poses, STATE_SIZE))
    out[:, 0] = state
    for k in range(1, n_poses):
        for _ in range(substeps):
            k1 = dynamics(state, angles, cfg, robot)
            k2 = dynamics(state + 0.5 * h * k1, angles, cfg, robot)
            k3 = dynamics(state + 0.5 * h * k2, angles, cfg, robot)
            k4 = dynamics(state + h * k3, angles, cfg, robot)
            state = state + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[:, k] = state
    return out


def trajectory_poses(cfg: TrajectoryConfig, robot: RobotConfig) -> np.ndarray:
    """(n_angles, n_poses, 3) poses (x, y, heading) of the departure-angle family, metres/radians."""
    return integrate(cfg, robot)[..., :3]


def pose_times(cfg: TrajectoryConfig) -> np.ndarray:
    """(n_poses,) times of the stored poses, seconds."""
    return np.arange(int(round(cfg.horizon / cfg.pose_dt)) + 1) * cfg.pose_dt
