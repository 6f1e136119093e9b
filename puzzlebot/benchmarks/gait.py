"""Gait benchmark: the collective 120-cycle run at the default resolution; real-time factor and wall time.

The scene is built once. A 1-cycle run warms up (untimed, seconds); then `--repeats` full runs
(default 1: a 120-cycle run takes about 5 minutes on the shared 2-core machine; `--repeats 3` gives a
median of three) take turns with the peer: a bare `mujoco.mj_step` loop on the same model from rest,
no wires, no measurements. `overhead` is the gait's seconds per physics step over the bare loop's, from
the same run. The bare loop covers the same number of steps up to `PEER_MIN_STEPS`, and a tenth of
them beyond (at 120 cycles, 12 cycles' worth: the peer stays at about 6 % of the run); its
`bare_steps` are recorded. The run is deterministic (docs/gait.md): the slip series of every timed
run must be identical, and the warm-up's must equal their first rows (`slip_identical`).
Target (issue 7): under 5 minutes on a 2-core machine.
"""

from __future__ import annotations

import argparse
import logging
import math
import statistics
import time

from puzzlebot.commands.bench import int_at_least

HELP = "two docked modules, rotation gait in MuJoCo: real-time factor of the collective 120-cycle run"
REPEATS = 1
REPEATS_HELP = ("timed full gait runs (after an untimed 1-cycle warm-up), each in turn with the bare mj_step "
                "peer; the median is reported; a 120-cycle run takes minutes")
PEER_FRACTION = 0.1
PEER_MIN_STEPS = 600

log = logging.getLogger("puzzlebot")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cycles", type=int_at_least(1), default=120, help="gait cycles (default 120)")
    p.add_argument("--scenario", choices=("collective", "single"), default="collective")


def run(args: argparse.Namespace) -> dict:
    from dataclasses import replace

    import mujoco
    import numpy as np

    from sim_env.gait import GaitParams, design_params
    from sim_env.gait import run as run_gait
    from sim_env.scene import build_pair, mujoco_version

    p, _ = design_params(None, GaitParams(scenario=args.scenario, cycles=args.cycles))
    scene = build_pair(p.scene)
    dt = p.scene.timestep
    warm = run_gait(replace(p, cycles=1), scene)  # untimed: first-call costs of MuJoCo and the actuator

    runs, gait_times, bare_times = [], [], []
    steps = None
    bare_steps = None
    for k in range(args.repeats):
        res = run_gait(p, scene, progress=True)
        gait_times.append(res.wall_seconds)
        runs.append(res)
        if steps is None:
            steps = int(round(res.sim_seconds / dt))
            bare_steps = min(steps, max(PEER_MIN_STEPS, math.ceil(PEER_FRACTION * steps)))
        data = mujoco.MjData(scene.model)
        t0 = time.perf_counter()
        for _ in range(bare_steps):
            mujoco.mj_step(scene.model, data)
        bare_times.append(time.perf_counter() - t0)
        log.info("gait run %d/%d: %.2f s; bare mj_step, %d steps: %.2f s", k + 1, args.repeats, gait_times[-1],
                 bare_steps, bare_times[-1])

    identical = (all(np.array_equal(r.slip, runs[0].slip) for r in runs)
                 and np.array_equal(warm.slip, runs[0].slip[:len(warm.slip)]))
    if not identical:
        log.warning("bench gait: the slip differs between runs of the same gait; the run is not deterministic")
    wall = statistics.median(gait_times)
    bare = statistics.median(bare_times)
    res = runs[0]
    summary = res.summary()
    within = wall < 300.0 if args.cycles == 120 else None
    return {
        "scenario": args.scenario, "cycles": args.cycles, "sim_seconds": res.sim_seconds,
        "wall_seconds": wall, "wall_seconds_all": gait_times, "repeats": args.repeats,
        "warmup": "one untimed 1-cycle run",
        "realtime_factor": res.sim_seconds / wall,
        "steps": steps, "steps_per_second": steps / wall, "timestep_s": dt,
        "bare_steps": bare_steps, "bare_seconds": bare, "bare_seconds_all": bare_times,
        "bare_steps_per_second": bare_steps / bare,
        "overhead": (wall / steps) / (bare / bare_steps),
        "peer": "bare mujoco.mj_step loop on the same model from rest (no wires, no measurements), in turns",
        "slip_identical": bool(identical),
        "vertices": [len(m.points) for m in scene.modules], "mujoco": mujoco_version(),
        "target_wall_seconds": 300.0, "within_target": within,
        "positions": summary["positions"],
    }
