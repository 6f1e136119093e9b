"""`puzzlebot gait`: two docked soft modules in MuJoCo run a gait; slip and disconnection per docking position."""

from __future__ import annotations

import argparse
import csv
from dataclasses import replace
from pathlib import Path

HELP = "two docked modules in MuJoCo, N rotation-gait cycles: slip, disconnection, poses (CSV, JSON, PNG)"

PAPER = {
    "collective": "outer positions slipped about halfway; inner positions held (120 cycles)",
    "single": "one outer position broke after 32 cycles on average (3 trials); the other three held",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    p.add_argument("--scenario", choices=("collective", "single"), default="collective",
                   help="both modules run the gait, or module 0 only (default collective)")
    p.add_argument("--cycles", type=int, default=120, help="gait cycles (default 120)")
    p.add_argument("--period", type=float, default=None, help="seconds per gait cycle (default: the model's)")
    p.add_argument("--current", type=float, default=None, help="limb SMA current, A (default: the model's)")
    p.add_argument("--ground-friction", type=float, default=None, help="ground friction coefficient")
    p.add_argument("--tab-stiffness", type=float, default=None,
                   help="Young's modulus of the male tabs relative to the module's (default: from the lattice FEM)")
    p.add_argument("--design", type=Path, default=None,
                   help="file with a lattice design 'h1,h2,h3:w1,...,w5' (or JSON with a 'design' key) whose FEM "
                        "gives the tabs' stiffness (default: the uniform design)")
    p.add_argument("--seed", type=int, default=0, help="seed of the wires' force gains (default 0)")
    p.add_argument("--video", type=Path, default=None, help="render an MP4 offscreen (needs OpenGL and ffmpeg)")
    add_output_arguments(p, default_out="runs/gait")


def _design(path: Path | None):
    if path is None:
        return None
    import json

    from models.lattice import Design, check_design
    from puzzlebot.cli import UsageError

    if not path.is_file():
        raise UsageError(f"--design {path}: no such file; valid: a file with 'h1,h2,h3:w1,...,w5' or JSON with "
                         "a 'design' key (e.g. a simulate run's JSON)")
    text = path.read_text().strip()
    if text.startswith("{"):
        record = json.loads(text)
        if "design" not in record:
            raise UsageError(f"--design {path}: JSON without a 'design' key (it has {sorted(record)})")
        text = record["design"]
    design = Design.parse(text)
    check_design(design)
    return design


def run(args: argparse.Namespace) -> dict:
    from puzzlebot.cli import UsageError

    if args.video is not None:
        from sim_env.video import video_support

        reason = video_support()
        if reason:
            raise UsageError(f"--video {args.video}: cannot render: {reason}")
    if args.cycles < 0:
        raise UsageError(f"--cycles = {args.cycles} is invalid; valid range: [0, inf)")
    if args.seed < 0:
        raise UsageError(f"--seed = {args.seed} is invalid; valid range: [0, inf)")
    if args.design is not None and args.tab_stiffness is not None:
        raise UsageError(f"--design {args.design} and --tab-stiffness {args.tab_stiffness}: give one; the "
                         "design's lattice FEM sets the tabs' stiffness, --tab-stiffness sets it directly")
    from sim_env.gait import GaitParams, design_params
    from sim_env.gait import run as run_gait
    from sim_env.scene import build_pair

    p = GaitParams(scenario=args.scenario, cycles=args.cycles, seed=args.seed)
    interlock = {"used": args.tab_stiffness}
    if args.tab_stiffness is None:
        p, interlock = design_params(_design(args.design), p)
    if args.period is not None:
        p = replace(p, period=args.period)
    if args.current is not None:
        p = replace(p, wires=replace(p.wires, current=args.current))
    if args.ground_friction is not None:
        p = replace(p, scene=replace(p.scene, ground_friction=args.ground_friction))
    if args.tab_stiffness is not None:
        p = replace(p, scene=replace(p.scene, tab_young_scale=args.tab_stiffness))
    scene = build_pair(p.scene)
    if args.video is None:
        res = run_gait(p, scene, progress=True)
    else:
        from sim_env.video import Recorder

        with Recorder(scene.model, args.video) as video:  # frames of this run, as it runs
            res = run_gait(p, scene, progress=True, on_step=video)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    result = res.summary()
    result.update(scenario=args.scenario, paper=PAPER[args.scenario], tab_stiffness_scale=interlock,
                  seed=args.seed, period_s=p.period, timestep_s=p.scene.timestep, mass_scale=p.scene.mass_scale,
                  vertices=[len(m.points) for m in scene.modules])
    files = [_write_csv(res, out / f"gait_{args.scenario}.csv"), _plot(res, out / f"gait_{args.scenario}.png")]
    if args.video is not None:
        files.append(args.video)
    from puzzlebot.io import write_json_atomic

    files.append(out / f"gait_{args.scenario}.json")
    result["files"] = [str(f) for f in files]
    write_json_atomic(files[-1], result)
    return result


def _write_csv(res, path: Path) -> Path:
    import io

    from puzzlebot.io import write_text_atomic

    with io.StringIO(newline="") as fh:
        w = csv.writer(fh)
        head = ["cycle"]
        for n in res.names:
            head += [f"{n}_slip_mm", f"{n}_slip_fraction", f"{n}_engagement"]
        for i in range(res.poses.shape[1]):
            head += [f"module{i}_x_mm", f"module{i}_y_mm", f"module{i}_heading_deg"]
        w.writerow(head)
        for c in range(len(res.slip)):
            row = [c]
            for j in range(len(res.names)):
                row += [f"{res.slip[c, j] * 1e3:.6g}", f"{res.slip_fraction[c, j]:.6g}", f"{res.engagement[c, j]:.6g}"]
            for pose in res.poses[c]:
                row += [f"{pose[0] * 1e3:.6g}", f"{pose[1] * 1e3:.6g}", f"{pose[2] * 57.29577951308232:.6g}"]
            w.writerow(row)
        return write_text_atomic(path, fh.getvalue())


def _plot(res, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fem.io import save_figure

    fig, ax = plt.subplots(figsize=(6, 4))
    for j, n in enumerate(res.names):
        ax.plot(res.slip_fraction[:, j], "-" if n.startswith("outer") else "--", label=n)
    ax.axhline(0.5, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("gait cycle")
    ax.set_ylabel("slip / lock height")
    ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
