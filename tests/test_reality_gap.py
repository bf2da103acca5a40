"""The twin's reality gap: presets, severity, overrides, and a measurable effect of each perturbation."""

import math

import numpy as np
import pytest
from robot_server_process import server_process

from peg_envs.geometry import resolve_shape
from peg_envs.real import PegRealEnv, configure_twin
from peg_envs.robots.mujoco_robot import MujocoRobot
from peg_envs.robots.reality_gap import PRESETS, RealityGapConfig, gap_config, make_gap_robot
from peg_envs.robots.server_cli import parse_args
from peg_envs.robots.twin import make_twin

DOWN = np.array([0.0, 0.0, -0.005, 0.0, 0.0, 0.0])
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])
FREE = np.array([0.0, 0.0, 0.03])  # 30 mm above the hole: no contact


def robot(noise_seed=0, **gap):
    r = make_gap_robot(resolve_shape("square"), gap_config("none", **gap))
    r.set_hole_pose(np.zeros(3), 0.0)
    r.seed(noise_seed)
    r.move_to(FREE, UPRIGHT)
    r.tare()
    return r


def test_presets_and_severity():
    assert gap_config("none").is_none and gap_config("default", 0.0).is_none
    assert not gap_config("default").is_none
    assert gap_config("default", 2.0).latency == 2 * PRESETS["default"]["latency"]
    assert gap_config("default", 0.5).friction_scale == pytest.approx(1.25)
    assert gap_config("default", latency=3).latency == 3
    with pytest.raises(ValueError, match="reality_gap"):
        gap_config("medium")
    with pytest.raises(TypeError, match="unexpected keyword"):
        gap_config("default", lateny=3)
    with pytest.raises(ValueError, match="jitter"):
        gap_config("default", jitter=2.0)
    assert set(PRESETS["default"]) <= {f for f in RealityGapConfig.__dataclass_fields__}


def test_an_empty_gap_robot_is_the_plain_robot():
    plain = MujocoRobot(resolve_shape("square"))
    gapped = robot()
    plain.set_hole_pose(np.zeros(3), 0.0)
    plain.move_to(FREE, UPRIGHT)
    plain.tare()
    for _ in range(20):
        assert plain.command_twist_floats(DOWN.tolist()) == gapped.command_twist_floats(DOWN.tolist())


def periods_to_move(r, periods=8):
    for i in range(periods):
        if r.command_twist(DOWN).linear_velocity[2] < -1e-4:
            return i
    return periods


def test_latency_delays_the_response_by_its_periods():
    base = periods_to_move(robot())
    assert periods_to_move(robot(latency=2)) == base + 2
    assert periods_to_move(robot(latency=1)) == base + 1


def test_twist_lag_slows_the_speed_up():
    plain, lagged = robot(), robot(twist_lag=0.1)
    v_plain = [plain.command_twist(DOWN).linear_velocity[2] for _ in range(5)]
    v_lag = [lagged.command_twist(DOWN).linear_velocity[2] for _ in range(5)]
    assert abs(v_lag[1]) < 0.7 * abs(v_plain[1])  # 60 ms into a 100 ms lag


def test_bias_shifts_the_tared_force_and_seeded_draws_repeat():
    a, b, c = robot(3, force_bias=1.0), robot(3, force_bias=1.0), robot(4, force_bias=1.0)
    fa = a.read_state().force
    assert np.linalg.norm(fa) > 0.05  # the plain robot reads 0 here
    np.testing.assert_array_equal(fa, b.read_state().force)
    assert not np.allclose(fa, c.read_state().force)


def test_drift_grows_with_time_since_tare():
    r = robot(1, force_drift=0.5)
    f0 = r.read_state().force
    for _ in range(100):  # 3 s at rest
        state = r.command_twist(np.zeros(6))
    assert np.linalg.norm(state.force - f0) == pytest.approx(3.0 * np.linalg.norm(r._drift), rel=0.05)


def test_noise_and_filter():
    noisy, filtered = robot(force_noise=0.5), robot(force_noise=0.5, filter_cutoff=2.0)
    fn = np.array([noisy.command_twist(np.zeros(6)).force for _ in range(200)])
    ff = np.array([filtered.command_twist(np.zeros(6)).force for _ in range(200)])
    assert fn[:, 0].std() == pytest.approx(0.5, rel=0.2)
    assert ff[:, 0].std() < 0.6 * fn[:, 0].std()


def test_physical_changes_reach_the_model():
    plain, r = robot(), robot(peg_mass_scale=2.0, friction_scale=1.5, contact_stiffness_scale=4.0,
                              contact_damping_scale=0.5, tool_stiffness_scale=0.5)
    peg = plain.model.geom("peg").id
    assert r.model.geom_friction[peg, 0] == pytest.approx(1.5 * plain.model.geom_friction[peg, 0])
    np.testing.assert_allclose(r.model.geom_solref[peg], plain.model.geom_solref[peg] * (0.5, 0.5))
    assert r.model.body_mass[r.model.body("peg").id] == pytest.approx(2 * plain.model.body_mass[plain.model.body("peg").id])
    assert r.model.actuator_gainprm[0, 0] == pytest.approx(0.5 * plain.model.actuator_gainprm[0, 0])


def test_hole_bias_moves_the_true_hole():
    r = robot(hole_bias=(1e-3, -2e-3, math.radians(0.5)))
    body = r.model.body("hole").id
    np.testing.assert_allclose(r.model.body_pos[body], (1e-3, -2e-3, 0.0))
    assert 2 * math.atan2(r.model.body_quat[body, 3], r.model.body_quat[body, 0]) == pytest.approx(math.radians(0.5))


def test_twin_from_python_and_cli():
    assert type(make_twin("square", reality_gap="none").robot) is MujocoRobot
    twin = make_twin("square", reality_gap="default", gap_overrides={"latency": 2})
    assert twin.robot.gap.latency == 2 and twin.robot.gap.friction_scale == 1.5
    args = parse_args(["--reality-gap", "hard", "--gap", "latency=3", "--gap-severity", "0.5"])
    assert (args.reality_gap, dict(args.gap), args.gap_severity) == ("hard", {"latency": 3}, 0.5)


def test_served_default_gap_runs_an_episode():
    with server_process("--robot", "mujoco", "--reality-gap", "default", "--watchdog", "5") as (_, address):
        env = PegRealEnv(address, reset_hook=configure_twin)
        try:
            env.reset(seed=0)
            _, _, _, _, info = env.step((2, np.array([0, 0, 0, 0, 0, 0, 0, 0, 3.0], dtype=np.float32)))
            assert info["exit_reason"] in ("force", "travel", "success") and not info["fault"]
        finally:
            env.close()
