"""Gymnasium env benchmark: env steps per second, single and vectorised, against the bare gait Runner.

Each case is reset once (resets, with their settling, are not timed); each
repeat then takes `--steps` steps of random currents (seeded), the cases
taking turns within the repeat; medians are reported. The peer, measured in
the same run, is the gait Runner holding the same currents for the same
control period (`Runner.drive`, the env's own stepping): `env_overhead` is
how much slower the env layer (validation, measurements, observation) makes a
step. The vector envs run `--envs` copies in Gymnasium's AsyncVectorEnv (one
process each) and SyncVectorEnv; their rates count the steps of all copies.
"""

from __future__ import annotations

import argparse

HELP = "the docked-pair Gymnasium env: steps per second, single and vector (sync, async), against the bare Runner"
REPEATS_HELP = "timed rounds of --steps steps, the cases in turns after one untimed round; medians are reported"
EXTRA_PACKAGES = ("gymnasium",)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from puzzlebot.commands.bench import int_at_least

    p.add_argument("--steps", type=int_at_least(1), default=20, help="env steps per repeat (default 20)")
    p.add_argument("--envs", type=int_at_least(1), default=2,
                   help="copies in the vector envs (default 2, one per core)")
    p.add_argument("--control-period", type=float, default=0.2, help="seconds per env step (default 0.2)")


def run(args: argparse.Namespace) -> dict:
    from importlib.metadata import version

    import numpy as np

    from puzzlebot.cli import UsageError
    from puzzlebot.timing import interleaved_medians
    from sim_env.env import PuzzleDockEnv
    from sim_env.envs import make_vector
    from sim_env.scene import mujoco_version

    if args.steps < 1 or args.envs < 1:
        raise UsageError(f"--steps = {args.steps}, --envs = {args.envs}: both must be in [1, inf)")
    kwargs = {"control_period": args.control_period}
    try:
        env = PuzzleDockEnv(**kwargs)
    except ValueError as exc:  # checked by the env, before any vector env is built
        raise UsageError(f"--control-period {args.control_period}: {exc}") from None
    actions = np.random.default_rng(0).uniform(0.0, 1.0, (args.steps, args.envs, *env.action_space.shape))

    # No TimeLimit: the repeats continue one episode and never autoreset (an untimed settle).
    vecs = {mode: make_vector("PuzzleDock-v0", args.envs, mode, max_episode_steps=-1, **kwargs)
            for mode in ("async", "sync")}

    def single():
        for a in actions[:, 0]:
            env.step(a)

    def bare():
        for a in actions[:, 0]:
            env.runner.drive(env.control_period, a)

    def vector(v):
        def go():
            for a in actions:
                v.step(a.astype(np.float32))
        return go

    # Steps only: every case is reset once, then its repeats continue the episode. The cases take turns
    # within each repeat, so that the load of this shared machine falls on all of them alike.
    env.reset(seed=0)
    for v in vecs.values():
        v.reset(seed=list(range(args.envs)))
    cases = {"single": single, "runner": bare, **{k: vector(v) for k, v in vecs.items()}}
    try:
        times = interleaved_medians(cases, args.repeats)
    finally:
        for v in vecs.values():
            v.close()
    t_env, t_bare = times["single"], times["runner"]
    rates = {k: args.envs * args.steps / times[k] for k in vecs}
    steps_per_second = args.steps / t_env
    result = {
        "steps_per_second": steps_per_second,
        "vector_steps_per_second": rates["async"],
        "sync_vector_steps_per_second": rates["sync"],
        "vectorization": "async", "num_envs": args.envs,
        "vector_speedup": rates["async"] / steps_per_second,
        "runner_steps_per_second": args.steps / t_bare,
        "env_overhead": t_env / t_bare,
        "physics_steps_per_second": steps_per_second * env.substeps,
        "control_period_s": env.control_period, "substeps": env.substeps, "timestep_s": env.params.scene.timestep,
        "force_every": env.params.force_every, "steps_per_repeat": args.steps, "repeats": args.repeats,
        "vertices": [len(m.points) for m in env.scene.modules], "mujoco": mujoco_version(),
        "gymnasium": version("gymnasium"),
    }
    env.close()
    return result
