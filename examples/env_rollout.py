"""The rotation-gait stress test through the Gymnasium env (paper section IV-C; issue 8).

Two docked modules (`PuzzleDock-v0`) run the open-loop rotation gait through
the `LimbStates` wrapper: each module holds one limb state after the other,
one gait state per quarter period, split into env steps of one control period.
Per step the script logs the reward and its terms, the slip and engagement of
the four docking positions and the assembly's pose; per cycle the slip, which
equals `puzzlebot gait`'s for the same settings (the env steps the gait's
Runner, and the episode starts without pose noise). The paper reports the outer positions slipping about halfway over
120 cycles and the inner ones holding; `docs/gait.md` compares the model.

    python examples/env_rollout.py --cycles 3 --out runs/example-env
"""

import argparse
import csv
import json
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np

import sim_env
from sim_env.gait import GaitParams, design_params
from sim_env.wrappers import LimbStates


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=3, help="gait cycles (default 3)")
    p.add_argument("--scenario", choices=("collective", "single"), default="collective")
    p.add_argument("--control-period", type=float, default=0.2, help="seconds per env step (default 0.2)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episode (reset)")
    p.add_argument("--out", type=Path, default=Path("runs/example-env"))
    p.add_argument("--smoke", action="store_true", help="one short cycle, for the test suite")
    args = p.parse_args(argv)
    params, _ = design_params(None, GaitParams(scenario=args.scenario))
    if args.smoke:
        args.cycles, params = 1, replace(params, period=1.6, settle=0.1)
    sim_env.register_envs()
    # No initial pose noise: the episode then starts where `puzzlebot gait` does.
    env = LimbStates(gym.make("PuzzleDock-v0", params=params, control_period=args.control_period,
                              pose_noise=0.0, heading_noise=0.0, max_episode_steps=-1))
    hold = params.period / len(params.gait)
    per_state = round(hold / args.control_period)
    if abs(per_state * args.control_period - hold) > 1e-9:
        raise SystemExit(f"--control-period {args.control_period} must divide the gait's hold of {hold:g} s")

    names = [q.name for q in env.unwrapped.scene.positions]
    obs, info = env.reset(seed=args.seed)
    rows, per_cycle, ret = [], [info["slip"] * 1e3], 0.0
    for cycle in range(args.cycles):
        for state in params.gait:
            for _ in range(per_state):
                obs, reward, terminated, truncated, info = env.step([state, state])
                ret += reward
                rows.append([cycle, state, info["time"], reward, info["reward_task"], info["reward_slip"],
                             info["reward_energy"], *(info["slip"] * 1e3), *obs["engagement"],
                             *(info["assembly_pose"][:2] * 1e3), np.degrees(info["assembly_pose"][2])])
        per_cycle.append(info["slip"] * 1e3)
        print(f"cycle {cycle + 1}: slip " + ", ".join(f"{n} {s:.3f} mm" for n, s in zip(names, per_cycle[-1])))
        if terminated:
            print("a docking position disconnected: episode over")
            break
    env.close()

    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "env_rollout.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["cycle", "state", "time_s", "reward", "reward_task", "reward_slip", "reward_energy",
                    *(f"{n}_slip_mm" for n in names), *(f"{n}_engagement" for n in names),
                    "x_mm", "y_mm", "heading_deg"])
        w.writerows(rows)
    summary = {"scenario": args.scenario, "cycles": len(per_cycle) - 1, "steps": len(rows), "return": ret,
               "control_period_s": args.control_period, "positions": names,
               "slip_mm_per_cycle": np.array(per_cycle).tolist()}
    (args.out / "env_rollout.json").write_text(json.dumps(summary, indent=2))
    print(f"return {ret:.4f} over {len(rows)} steps; wrote {args.out / 'env_rollout.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
