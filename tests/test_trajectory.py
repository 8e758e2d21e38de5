import numpy as np
import pytest
from scipy.integrate import solve_ivp

from depthnav.config import RobotConfig, TrajectoryConfig
from depthnav.trajectory import departure_angles, dynamics, initial_state, integrate, pose_times


def test_angle_grid_matches_the_paper():
    angles = departure_angles(TrajectoryConfig())
    assert angles.shape == (51,)
    assert angles[0] == pytest.approx(-0.4) and angles[-1] == pytest.approx(0.4)
    assert np.diff(angles) == pytest.approx(np.full(50, 0.016))


def test_rk4_matches_a_high_accuracy_reference_within_a_millimetre():
    cfg, robot = TrajectoryConfig(), RobotConfig()
    angles = departure_angles(cfg)
    ours = integrate(cfg, robot)

    def rhs(_t, y):
        return dynamics(y.reshape(-1, 8), angles, cfg, robot).ravel()

    ref = solve_ivp(rhs, (0.0, cfg.horizon), initial_state(cfg, len(angles)).ravel(), method="DOP853",
                    rtol=1e-11, atol=1e-12, t_eval=pose_times(cfg), max_step=0.01)
    ref_states = ref.y.T.reshape(len(pose_times(cfg)), len(angles), 8).transpose(1, 0, 2)
    assert np.abs(ours[..., :2] - ref_states[..., :2]).max() < 1e-3


def _reference_rk4(cfg: TrajectoryConfig, robot: RobotConfig, angles: np.ndarray, state: np.ndarray) -> np.ndarray:
    """The vectorised model integrated by plain NumPy RK4: what the compiled integrator replaced."""
    h, substeps = cfg.integration_dt, int(round(cfg.pose_dt / cfg.integration_dt))
    out = [state]
    for _ in range(len(pose_times(cfg)) - 1):
        for _ in range(substeps):
            k1 = dynamics(state, angles, cfg, robot)
            k2 = dynamics(state + 0.5 * h * k1, angles, cfg, robot)
            k3 = dynamics(state + 0.5 * h * k2, angles, cfg, robot)
            k4 = dynamics(state + h * k3, angles, cfg, robot)
            state = state + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out.append(state)
    return np.stack(out, axis=1)


@pytest.mark.parametrize("integration_dt", [0.01, 0.05])
def test_compiled_integrator_equals_the_numpy_reference_from_moving_starts(integration_dt):
    """The planners' candidates start at the robot's speed and turn rate, some at the limits,
    where the saturation switches: the compiled integrator must reproduce NumPy RK4 of the
    model (the same arithmetic; from rest both are within 1 mm of DOP853, tested above)."""
    cfg, robot = TrajectoryConfig(integration_dt=integration_dt), RobotConfig()
    rng = np.random.default_rng(3)
    n = 40
    angles = rng.uniform(-cfg.max_angle, cfg.max_angle, n)
    state0 = initial_state(cfg, n)
    state0[:, 3] = rng.uniform(0.0, robot.max_speed, n)
    state0[:, 4] = rng.uniform(-robot.max_turn_rate, robot.max_turn_rate, n)
    state0[:4, 3], state0[4:8, 4] = robot.max_speed, robot.max_turn_rate
    ours = integrate(cfg, robot, angles, state0)
    reference = _reference_rk4(cfg, robot, angles, state0.copy())
    assert np.abs(ours - reference).max() < 1e-12


def test_reach_headings_and_limits():
    cfg, robot = TrajectoryConfig(), RobotConfig()
    states = integrate(cfg, robot)
    assert states.shape == (51, 101, 8)
    reach = np.hypot(states[:, -1, 0], states[:, -1, 1])
    assert reach == pytest.approx(np.full(51, 4.96), abs=0.02)  # from rest at 0.5 m/s for 10 s
    assert states[:, -1, 2] == pytest.approx(departure_angles(cfg), abs=0.01)  # headings converge
    assert np.all(np.abs(states[..., 3]) <= robot.max_speed + 1e-9)
    dv = np.diff(states[..., 3], axis=1) / cfg.pose_dt
    dw = np.diff(states[..., 4], axis=1) / cfg.pose_dt
    assert np.abs(dv).max() <= robot.max_accel + 1e-6
    assert np.abs(dw).max() <= robot.max_turn_accel + 1e-6
    # Mirror symmetry: angle -a is angle a reflected in the x axis.
    assert states[::-1, :, 1] == pytest.approx(-states[:, :, 1], abs=1e-9)


def test_nose_point_tracks_u_when_unsaturated():
    """Away from the limits the controller makes the nose point's acceleration equal u."""
    cfg = TrajectoryConfig()
    robot = RobotConfig(max_accel=1e6, max_turn_accel=1e6, max_speed=1e6, max_turn_rate=1e6)
    angle = np.array([0.3])
    state = np.array([[0.1, 0.05, 0.2, 0.3, 0.1, 0.12, 0.2, 0.06]])

    def nose(s):
        return s[:, :2] + s[:, 5:6] * np.stack([np.cos(s[:, 2]), np.sin(s[:, 2])], axis=1)

    h = 1e-4
    f = dynamics(state, angle, cfg, robot)
    traj = integrate(TrajectoryConfig(horizon=2 * h, pose_dt=h, integration_dt=h / 10), robot, angle, state)
    accel = (nose(traj[:, 2]) - 2 * nose(traj[:, 1]) + nose(traj[:, 0])) / h ** 2
    qd = np.array([[f[0, 0] + f[0, 5] * np.cos(0.2) - 0.12 * 0.1 * np.sin(0.2),
                    f[0, 1] + f[0, 5] * np.sin(0.2) + 0.12 * 0.1 * np.cos(0.2)]])
    u = -cfg.c_p * (nose(state) - state[:, 6:8]) - cfg.c_d * (qd - cfg.speed * np.array([[np.cos(0.3), np.sin(0.3)]]))
    assert accel == pytest.approx(u, abs=1e-3)
