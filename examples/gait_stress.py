"""Locomotion stress test: two docked soft modules run the rotation gait in MuJoCo; slip per docking position.

Problem (paper section IV-C, Figs. 8-9): two cube modules docked along one
jigsaw edge, each limb an SMA wire; the rotation gait heats one limb after the
other (docked limbs idle). Paper: in 120 cycles with both modules actuated the
outer positions slipped about halfway and the inner held; with one module
actuated one outer position broke after 32 cycles on average. The run prints
slip / lock height per position and plots it against the cycle.

    python3 examples/gait_stress.py --scenario single --cycles 120 --out runs/example-gait [--smoke]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from sim_env.gait import SCENARIOS, design_params, run


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", choices=SCENARIOS, default="collective")
    p.add_argument("--cycles", type=int, default=120)
    p.add_argument("--out", type=Path, default=Path("runs/example-gait"))
    p.add_argument("--smoke", action="store_true", help="two cycles")
    args = p.parse_args(argv)
    params, interlock = design_params()  # the uniform design's tab stiffness, from the lattice FEM
    params = replace(params, scenario=args.scenario, cycles=2 if args.smoke else args.cycles)
    res = run(params, progress=True)
    for j, name in enumerate(res.names):
        broke = res.disconnected_at[j]
        print(f"{name}: slip {res.slip[-1, j] * 1e3:.2f} mm = {res.slip_fraction[-1, j]:.2f} of the lock height"
              + (f", disconnected at cycle {broke}" if broke is not None else ""))
    print(f"{res.sim_seconds:.0f} s simulated in {res.wall_seconds:.0f} s (tab stiffness x{interlock['used']:.3f})")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    for j, name in enumerate(res.names):
        ax.plot(res.slip_fraction[:, j], label=name)
    ax.set_xlabel("gait cycle")
    ax.set_ylabel("slip / lock height")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / f"gait_{args.scenario}.png", dpi=110)


if __name__ == "__main__":
    main()
