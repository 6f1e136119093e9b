"""Gait benchmark: the collective 120-cycle run at the default resolution; real-time factor and wall time.

One run (not a median: a full run takes minutes; `--repeats` is ignored).
Target (issue 7): under 5 minutes on a 2-core machine.
"""

from __future__ import annotations

import argparse

HELP = "two docked modules, rotation gait in MuJoCo: real-time factor of the collective 120-cycle run"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cycles", type=int, default=120, help="gait cycles (default 120)")
    p.add_argument("--scenario", choices=("collective", "single"), default="collective")


def run(args: argparse.Namespace) -> dict:
    from puzzlebot.io import write_json_atomic
    from sim_env.gait import GaitParams, design_params
    from sim_env.gait import run as run_gait
    from sim_env.scene import build_pair, mujoco_version

    p, _ = design_params(None, GaitParams(scenario=args.scenario, cycles=args.cycles))
    scene = build_pair(p.scene)
    res = run_gait(p, scene, progress=True)
    summary = res.summary()
    steps = res.sim_seconds / p.scene.timestep
    result = {
        "scenario": args.scenario, "cycles": args.cycles, "sim_seconds": res.sim_seconds,
        "wall_seconds": res.wall_seconds, "realtime_factor": summary["realtime_factor"],
        "steps_per_second": steps / res.wall_seconds, "timestep_s": p.scene.timestep,
        "vertices": [len(m.points) for m in scene.modules], "mujoco": mujoco_version(),
        "target_wall_seconds": 300.0, "within_target": res.wall_seconds < 300.0 if args.cycles == 120 else None,
        "positions": summary["positions"],
    }
    write_json_atomic(args.out / "bench_gait.json", result)
    return result
