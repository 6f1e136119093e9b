"""The registered Gymnasium ids of the docked-module env; importing this module registers them.

`sim_env.register_envs()` imports it (gymnasium's import, about 0.2 s, is kept off `import sim_env`);
`gymnasium.make("sim_env.envs:PuzzleDock-v0")` imports it too.
"""

from __future__ import annotations

import gymnasium as gym

MAX_EPISODE_STEPS = 200
"""TimeLimit of every id: 40 s at the default 0.2 s control period, ten 4 s rotation-gait cycles."""
IDS = {"PuzzleDock-v0": "move", "PuzzleDockRotate-v0": "rotate", "PuzzleDockHold-v0": "hold"}
"""id -> task of `sim_env.env.PuzzleDockEnv` (two docked modules; other arguments through `gymnasium.make`)."""

for _id, _task in IDS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point="sim_env.env:PuzzleDockEnv", max_episode_steps=MAX_EPISODE_STEPS,
                     kwargs={"task": _task})


def make_vector(env_id: str, num_envs: int, mode: str = "async", **kwargs):
    """`num_envs` copies of a registered id in Gymnasium's AsyncVectorEnv ('async': a process each) or
    SyncVectorEnv ('sync'); kwargs go to `gymnasium.make` (the env's arguments, max_episode_steps)."""
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode, **kwargs)
