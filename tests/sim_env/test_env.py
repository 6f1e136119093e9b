"""The docked-module Gymnasium env: the API contract, determinism, rewards, the gait through it, actions, rendering."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

import sim_env
from models.errors import ParameterError
from sim_env.env import PuzzleDockEnv
from sim_env.gait import GaitParams, run
from sim_env.wrappers import LimbStates

IDS = sim_env.register_envs()
CHEAP = {"params": GaitParams(settle=0.0), "control_period": 0.04}
"""No settling and two physics steps per env step: the contract checks, not the physics."""


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_on_every_registered_id(env_id):
    env = gym.make(env_id, **CHEAP)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # Render modes are checked below: 'human' needs a display, which this machine lacks.
        check_env(env.unwrapped, skip_render_check=True)
    env.close()
    # The checker's only remarks: poses, velocities and tips are unbounded, as they physically are.
    assert {str(w.message) for w in caught if "infinity" not in str(w.message)} == set()


def test_ids_are_registered_with_a_time_limit_that_truncates():
    assert IDS == ("PuzzleDock-v0", "PuzzleDockRotate-v0", "PuzzleDockHold-v0")
    assert gym.spec("PuzzleDockHold-v0").max_episode_steps == 200
    env = gym.make("PuzzleDock-v0", max_episode_steps=2, **CHEAP)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, np.float32)
    assert env.step(zero)[3] is False
    assert env.step(zero)[3] is True
    assert env.unwrapped.task == "move" and gym.make("PuzzleDockRotate-v0", **CHEAP).unwrapped.task == "rotate"


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for a in actions:
        obs, reward, *_ = env.step(a)
        out.append(obs)
        rewards.append(reward)
    return out, rewards


def test_same_seed_same_actions_same_trajectory_other_seed_differs():
    env = PuzzleDockEnv(task="hold", **CHEAP)  # hold: random pushes every step, besides the initial pose
    actions = np.random.default_rng(0).uniform(0, 1, (3, 8))
    a, ra = _rollout(env, 7, actions)
    b, rb = _rollout(env, 7, actions)
    c, rc = _rollout(env, 8, actions)
    for x, y in zip(a, b):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    assert ra == rb
    assert not np.array_equal(a[0]["pose"], c[0]["pose"]) and ra != rc


@pytest.mark.parametrize("task", ["move", "rotate", "hold"])
def test_reward_is_the_sum_of_its_terms_and_energy_is_i2_r_t(task):
    env = PuzzleDockEnv(task=task, **CHEAP)
    env.reset(seed=0)
    for a in np.random.default_rng(1).uniform(0, 1, (2, 8)):
        _, reward, _, _, info = env.step(a)
        assert reward == info["reward_task"] + info["reward_slip"] + info["reward_energy"]
        assert info["reward_slip"] <= 0 and info["reward_energy"] < 0
    one = np.zeros(8)
    one[2] = 0.5
    _, _, _, _, info = env.step(one)
    sma, wire = env.params.wires.sma, env.runner.actuator.wires[2]
    joules = 0.5 ** 2 * sma.resistance_per_length * wire.length_mm * 0.04
    assert info["energy"] == pytest.approx(joules, rel=1e-12)
    assert info["reward_energy"] == pytest.approx(-0.01 * joules, rel=1e-12)


def _displace(env, shift=(0.0, 0.0), degrees=0.0):
    """Move the whole assembly rigidly: a translation and a rotation about its rest centroid."""
    sc, d = env.scene, env.runner.data
    c = np.vstack([m.points for m in sc.modules]).mean(axis=0)
    t = np.radians(degrees)
    rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    for i, m in enumerate(sc.modules):
        d.qpos[sc.qadr[i][:, :2]] = (m.points - c) @ rot.T + c + shift - m.points


@pytest.mark.parametrize("task, kwargs, shift, degrees, expected", [
    ("move", {"direction": np.pi / 2}, (0.0, 1e-3), 0.0, 1.0),
    ("move", {"direction": 0.0}, (0.0, 1e-3), 0.0, 0.0),
    ("move", {"direction": -np.pi / 2}, (0.0, 1e-3), 0.0, -1.0),
    ("rotate", {"spin": 1}, (0.0, 0.0), 1.0, 1.0),
    ("rotate", {"spin": -1}, (0.0, 0.0), 1.0, -1.0),
    ("hold", {"disturbance": 0.0}, (1e-3, 0.0), 0.0, -1.0),
    ("hold", {"disturbance": 0.0}, (0.0, 0.0), 2.0, -2.0),
])
def test_task_term_measures_the_assembly_motion_in_mm_and_degrees(task, kwargs, shift, degrees, expected):
    env = PuzzleDockEnv(task=task, pose_noise=0.0, heading_noise=0.0, slip_weight=0.0, **kwargs, **CHEAP)
    env.reset(seed=0)
    _displace(env, shift, degrees)  # rigid: no elastic force, friction holds it during the step
    _, reward, _, _, info = env.step(np.zeros(8))
    assert info["reward_task"] == pytest.approx(expected, abs=0.01)
    assert reward == pytest.approx(info["reward_task"])  # no current, no slip weight


@pytest.mark.parametrize("scenario", ["collective", "single"])
def test_open_loop_rotation_gait_through_the_env_gives_the_gait_slip_series(scenario):
    p = GaitParams(scenario=scenario, cycles=2, period=1.6, settle=0.1)
    ref = run(p)
    env = LimbStates(PuzzleDockEnv(params=p, control_period=0.2, pose_noise=0.0, heading_noise=0.0))
    _, info = env.reset(seed=0)
    slips = [info["slip"]]
    steps_per_state = round(p.period / len(p.gait) / 0.2)
    assert steps_per_state == 2  # each gait state spans several env steps: the hold is split
    for _ in range(p.cycles):
        for state in p.gait:
            for _ in range(steps_per_state):
                obs, _, terminated, _, info = env.step([state, state])
        slips.append(info["slip"])
    assert not terminated
    np.testing.assert_array_equal(np.array(slips), ref.slip)  # bit-identical: the same calls in the same order
    np.testing.assert_allclose(obs["pose"], ref.poses[-1], rtol=1e-6, atol=1e-9)  # float32 observation
    assert np.abs(ref.slip[-1]).max() > 1e-4  # the gait did load the interlocks: the comparison means something


def test_actions_outside_the_box_are_clipped_before_the_physics_nan_is_rejected():
    env = PuzzleDockEnv(**CHEAP)
    wild = np.array([-1.0, 2.0, 0.5, 0, 0, 0, 0, 3.0])
    inside = np.clip(wild, 0, env.params.wires.sma.max_current)
    a, _ = _rollout(env, 0, [wild, wild])
    _, _, _, _, wild_info = env.step(wild)
    assert wild_info["action_clipped"] and np.array_equal(wild_info["current"], inside)
    b, _ = _rollout(env, 0, [inside, inside])
    _, _, _, _, info = env.step(inside)
    assert not info["action_clipped"] and wild_info["energy"] == info["energy"]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x["activation"], y["activation"])
        np.testing.assert_array_equal(x["tips"], y["tips"])
    with pytest.raises(ParameterError, match=r"action = \[nan.*\[0, 1\] A"):
        env.step(np.full(8, np.nan))
    with pytest.raises(ParameterError, match=r"action shape = \(3,\)"):
        env.step(np.zeros(3))


def test_bad_arguments_name_the_valid_values():
    with pytest.raises(ParameterError, match=r"n_modules = 3 .*valid range: 2"):
        PuzzleDockEnv(n_modules=3, **CHEAP)
    with pytest.raises(ParameterError, match=r"control_period = 0.05 .*multiple of .* 0.04 s"):
        PuzzleDockEnv(params=CHEAP["params"], control_period=0.05)
    with pytest.raises(ParameterError, match="task"):
        PuzzleDockEnv(task="fly", **CHEAP)
    with pytest.raises(ParameterError, match="options"):
        PuzzleDockEnv(**CHEAP).reset(seed=0, options={"pose": 1})
    with pytest.raises(ParameterError, match=r"width = 0 is invalid; valid range: integers in \[1, inf\) pixels"):
        PuzzleDockEnv(width=0, **CHEAP)


def test_limb_states_heat_the_gait_limbs_at_the_on_current():
    env = LimbStates(PuzzleDockEnv(**CHEAP))
    assert env.action_space == gym.spaces.MultiDiscrete([16, 16])
    env.reset(seed=0)
    _, _, _, _, info = env.step([0b1111, 0b0001])
    docked = [m.docked_slot for m in env.unwrapped.scene.modules]
    on = env.unwrapped.params.wires.current
    # Module 0: every limb but the docked one; module 1: limb 0 unless it is the docked one.
    expected = np.array([on * (k != docked[0]) for k in range(4)] + [on * (k == 0 != docked[1]) for k in range(4)])
    assert expected.sum() > 3 * on
    np.testing.assert_array_equal(info["current"], expected)
    with pytest.raises(ParameterError, match="action"):
        env.step([16, 0])


@pytest.mark.parametrize("terminate", [True, False])
def test_pulling_the_modules_apart_disconnects_and_terminates_if_configured(terminate):
    env = PuzzleDockEnv(terminate_on_disconnect=terminate, pose_noise=0.0, heading_noise=0.0, **CHEAP)
    _, info = env.reset(seed=0)
    assert not info["disconnected"].any()
    sc, d = env.scene, env.runner.data
    d.qpos[sc.qadr[1][:, 1]] += 0.025  # module 1 moved 25 mm off the shared edge: every tab out of its slot
    obs, _, terminated, _, info = env.step(np.zeros(8))
    assert info["disconnected"].all() and np.all(obs["engagement"] == 0)
    assert terminated is terminate


def test_rgb_array_frames_do_not_change_the_trajectory():
    env = PuzzleDockEnv(render_mode="rgb_array", width=64, height=48, **CHEAP)
    plain = PuzzleDockEnv(**CHEAP)
    env.reset(seed=0)
    plain.reset(seed=0)
    frame = env_render_passive_checker(env)  # Gymnasium's own render check
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    for a in np.random.default_rng(2).uniform(0, 1, (2, 8)):
        obs = env.step(a)[0]
        env.render()
        np.testing.assert_array_equal(obs["tips"], plain.step(a)[0]["tips"])
    assert env.metadata["render_fps"] == pytest.approx(25.0)
    env.close()
    env.close()  # closing twice is allowed


def test_render_modes_say_why_they_cannot_run(monkeypatch):
    def no_gl(*args, **kwargs):
        raise RuntimeError("no EGL device")

    with monkeypatch.context() as m:
        m.setattr("mujoco.Renderer", no_gl)
        with pytest.raises(RuntimeError, match=r"render_mode='rgb_array' cannot run here: offscreen OpenGL.*no EGL"):
            PuzzleDockEnv(render_mode="rgb_array", **CHEAP)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match=r"render_mode='human' cannot run here: no display"):
        PuzzleDockEnv(render_mode="human", **CHEAP)
    with pytest.raises(ParameterError, match="render_mode"):
        PuzzleDockEnv(render_mode="ascii", **CHEAP)


def test_module_velocity_is_recovered_from_a_rigid_velocity_field():
    from sim_env.metrics import velocities

    env = PuzzleDockEnv(**CHEAP)
    env.reset(seed=0)
    sc, d = env.scene, env.runner.data
    truth = np.array([[0.01, -0.02, 0.3], [-0.005, 0.0, -0.1]])
    for i, (vx, vy, w) in enumerate(truth):
        x = sc.vertices(d, i)[:, :2]
        r = x - sc.vertex_mass[i] @ x / sc.vertex_mass[i].sum()
        d.qvel[sc.dofadr[i][:, 0]] = vx - w * r[:, 1]
        d.qvel[sc.dofadr[i][:, 1]] = vy + w * r[:, 0]
    np.testing.assert_allclose(velocities(sc, d), truth, rtol=1e-10, atol=1e-12)


# -- the reward terms, the pushes, the noise and termination on known states (each had survived a mutation) --

def test_energy_counts_the_lead_resistance_of_every_wire():
    from models.sma import SMAParams
    from sim_env.actuation import WireParams

    params = GaitParams(settle=0.0, wires=WireParams(sma=SMAParams(lead_resistance=0.5)))
    env = PuzzleDockEnv(params=params, control_period=0.04)
    env.reset(seed=0)
    info = env.step(np.linspace(0.1, 0.8, 8))[4]
    a = info["current"]  # the docked limbs' 0
    sma, lengths = params.wires.sma, np.array([w.length_mm for w in env.runner.actuator.wires])
    joules = float(np.sum(a ** 2 * (sma.resistance_per_length * lengths + 0.5)) * 0.04)
    assert info["energy"] == pytest.approx(joules, rel=1e-12) and 0.5 * 0.04 * np.sum(a ** 2) > 0.1 * joules


def test_hold_measures_the_drift_from_the_reset_pose_at_every_step():
    env = PuzzleDockEnv(task="hold", disturbance=0.0, pose_noise=0.0, heading_noise=0.0, slip_weight=0.0, **CHEAP)
    env.reset(seed=0)
    _displace(env, (1e-3, 0.0))
    first = env.step(np.zeros(8))[4]["reward_task"]
    second = env.step(np.zeros(8))[4]["reward_task"]  # no motion in between: still 1 mm from the reset pose
    assert first == pytest.approx(-1.0, abs=0.01) and second == pytest.approx(-1.0, abs=0.01)


def test_rotation_across_half_a_turn_counts_the_short_way():
    from sim_env.metrics import assembly_pose

    env = PuzzleDockEnv(task="rotate", pose_noise=0.0, heading_noise=0.0, slip_weight=0.0, **CHEAP)
    env.reset(seed=0)
    _displace(env, degrees=179.0)
    env._last = assembly_pose(env.scene, env.runner.data)  # the step before ended at 179 degrees
    _displace(env, degrees=181.0)
    assert env.step(np.zeros(8))[4]["reward_task"] == pytest.approx(2.0, abs=0.01)  # not -358


def test_each_module_is_pushed_by_the_documented_normal_draw():
    import copy

    env = PuzzleDockEnv(task="hold", disturbance=0.3, **CHEAP)
    env.reset(seed=5)
    draw = copy.deepcopy(env.np_random).normal(0.0, 0.3, (2, 2))
    env.step(np.zeros(8))
    total = np.array([env.runner.data.xfrc_applied[bodies, :2].sum(axis=0) for bodies in env._bodies])
    np.testing.assert_allclose(total, draw, rtol=1e-12, atol=1e-15)


def test_the_initial_pose_is_displaced_by_the_documented_noise():
    import copy

    env = PuzzleDockEnv(pose_noise=0.002, heading_noise=0.1, params=GaitParams(settle=0.0), control_period=0.04)
    env.reset(seed=3)
    rng = copy.deepcopy(env.np_random)
    env.reset()  # the next episode's draws: shift, then turn
    shift, turn = rng.normal(0.0, 0.002, 2), rng.normal(0.0, 0.1)
    from sim_env.metrics import assembly_pose

    pose = assembly_pose(env.scene, env.runner.data)
    c = np.vstack([m.points for m in env.scene.modules]).mean(axis=0)
    rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    assert pose[2] == pytest.approx(turn, abs=1e-6)  # no settling: the displaced rest pose itself
    np.testing.assert_allclose(pose[:2], rot @ c + shift - c, atol=1e-6)


def test_one_disconnected_position_terminates_and_a_tab_pushed_in_costs_nothing(monkeypatch):
    import sim_env.env

    env = PuzzleDockEnv(**CHEAP)
    env.reset(seed=0)
    first = env.scene.positions[0]
    monkeypatch.setattr(sim_env.env, "disconnected", lambda s, h, pos, r: pos is first)
    _, _, terminated, truncated, info = env.step(np.zeros(8))
    assert info["disconnected"].tolist() == [True, False, False, False] and terminated and not truncated
    monkeypatch.undo()
    env.reset(seed=0)
    monkeypatch.setattr(env.runner, "measure", lambda: (np.array([-1e-3, -1e-3, 0.0, 0.0]), np.zeros(4),
                                                         np.zeros((2, 3))))
    assert env.step(np.zeros(8))[4]["reward_slip"] == 0.0


def test_an_action_at_the_box_top_is_not_reported_clipped_when_the_maximum_is_no_float32():
    from models.sma import SMAParams
    from sim_env.actuation import WireParams

    params = GaitParams(settle=0.0, wires=WireParams(sma=SMAParams(max_current=0.3), current=0.2))
    env = PuzzleDockEnv(params=params, control_period=0.04)
    env.reset(seed=0)
    top = env.action_space.high
    assert float(top[0]) > 0.3 and env.action_space.contains(top)  # float32(0.3) = 0.30000001
    info = env.step(top)[4]
    assert not info["action_clipped"] and info["current"].max() == 0.3
    assert env.step(top * 1.01)[4]["action_clipped"]


def test_the_docked_limbs_carry_no_current_unless_driven_as_on_the_hardware():
    """The bridge holds the docked limbs at 0 (`ChannelMap.idle`): by default so does the env, whatever the
    action; `docked_limbs="driven"` lets them pull (the tips move by about a millimetre in a second)."""
    from sim_env.hardware.bridge import ChannelMap

    docked = np.flatnonzero(ChannelMap().idle)  # module 0's limb 0 and module 1's limb 1: 0 and 5
    action = np.zeros(8, np.float32)
    action[docked] = 1.0
    tips = {}
    for mode in ("idle", "driven"):
        env = PuzzleDockEnv(docked_limbs=mode, pose_noise=0.0, heading_noise=0.0, params=GaitParams(settle=0.0),
                            control_period=0.2)
        for a in (action, np.zeros(8, np.float32)):
            env.reset(seed=0)
            for _ in range(5):
                obs, _, _, _, info = env.step(a)
            tips[mode, a.any()] = obs["tips"]
            if mode == "idle":
                assert not info["current"].any() and info["energy"] == 0.0
    np.testing.assert_array_equal(tips["idle", True], tips["idle", False])  # the action changed nothing
    assert np.abs(tips["driven", True] - tips["driven", False]).max() > 5e-4  # m
    with pytest.raises(ParameterError, match="docked_limbs = 'on'"):
        PuzzleDockEnv(docked_limbs="on", **CHEAP)
