"""Gymnasium's Sync and Async vector envs step the docked-module env exactly as single envs do."""

import gymnasium as gym
import numpy as np
import pytest

from sim_env.env import PuzzleDockEnv
from sim_env.envs import make_vector
from sim_env.gait import GaitParams

CHEAP = {"params": GaitParams(settle=0.0), "control_period": 0.04}


@pytest.mark.parametrize("mode, cls", [("sync", gym.vector.SyncVectorEnv), ("async", gym.vector.AsyncVectorEnv)])
def test_vector_env_matches_single_envs_for_the_same_seeds(mode, cls):
    seeds = [3, 4]
    actions = np.random.default_rng(0).uniform(0, 1, (2, 2, 8)).astype(np.float32)
    vec = make_vector("PuzzleDockHold-v0", 2, mode, **CHEAP)
    assert isinstance(vec, cls)
    try:
        obs, _ = vec.reset(seed=seeds)
        got = [obs]
        rewards = []
        for a in actions:
            obs, reward, terminated, truncated, _ = vec.step(a)
            got.append(obs)
            rewards.append(reward)
            assert not terminated.any() and not truncated.any()
    finally:
        vec.close()
    for i, seed in enumerate(seeds):
        env = PuzzleDockEnv(task="hold", **CHEAP)
        ref = [env.reset(seed=seed)[0]]
        ref_rewards = []
        for a in actions[:, i]:
            obs, reward, *_ = env.step(a)
            ref.append(obs)
            ref_rewards.append(reward)
        for step, (v, r) in enumerate(zip(got, ref)):
            for key in r:
                np.testing.assert_array_equal(v[key][i], r[key], err_msg=f"{key} at step {step}")
        np.testing.assert_array_equal(np.array(rewards)[:, i], ref_rewards)
    # The two envs (two seeds) are not copies of one another.
    assert not np.array_equal(got[0]["pose"][0], got[0]["pose"][1])


def test_bench_env_reports_the_rates_and_the_stepping_it_used(tmp_path, capsys):
    import json

    from puzzlebot.cli import main

    argv = ["bench", "env", "--steps", "1", "--repeats", "1", "--control-period", "0.04", "--out", str(tmp_path),
            "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps_per_second"] > 0 and out["vector_steps_per_second"] > 0
    assert out["physics_steps_per_second"] == pytest.approx(out["steps_per_second"] * 2)
    assert (out["control_period_s"], out["substeps"], out["timestep_s"], out["num_envs"]) == (0.04, 2, 0.02, 2)
    assert json.loads((tmp_path / "bench_env.json").read_text())["substeps"] == 2
