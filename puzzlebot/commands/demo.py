"""`puzzlebot demo`: the paper's pipeline end to end, with a report.

Stages run in order; each gets its own folder under --out and returns a
summary dict. A stage that fails is reported with its reason, the stages that
do not depend on it still run, and the exit code says whether all succeeded.
A stage whose FEM solve did not converge, or whose search had no successful
evaluation, has failed (`StageFailed`): its rows of the report's table say so
rather than show numbers of an unloaded tab.

The demo is a fixed pipeline, not a run to continue: each run starts afresh,
and a rerun into the same --out replaces the files of the earlier one (the
optimisation stage removes its old run logs first). `puzzlebot optimize
--resume` continues a search.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Collection

HELP = ("run the whole pipeline (topology, docking, optimisation, calibration, gait) and write a report next to "
        "the paper's numbers")
EPILOG = ("Each run starts afresh: a rerun into the same --out replaces the earlier run's files, the optimisation "
          "stage's run logs included. To continue a search, use `puzzlebot optimize --resume`.")
POSITIONS = ("upper", "lower")

log = logging.getLogger("puzzlebot.demo")


@dataclass(frozen=True)
class Stage:
    name: str
    run: Callable[[argparse.Namespace, Path, dict], dict]
    """(args, stage folder, results of earlier stages) -> summary."""
    needs: tuple[str, ...] = field(default=())


class StageFailed(RuntimeError):
    """A stage ran without error but has no result: a solve did not converge, or no evaluation succeeded."""


def _check_converged(sims: dict) -> None:
    """Raise StageFailed naming each position (key) whose simulation did not converge, with its status."""
    from models.docking import summary

    failed = {p: summary(sim)["status"] for p, sim in sims.items() if not sim.result.converged}
    if failed:
        raise StageFailed("; ".join(f"{p} solve {status}" for p, status in failed.items()))


def _topology(args: argparse.Namespace, out: Path, done: dict) -> dict:
    from puzzlebot.commands.topology import compute

    ns = argparse.Namespace(solid="cube", curve="jigsaw", edge=150.0, A=None, C=None, theta=None, n=None,
                            construction=None, thickness=5.0, out=out)
    return compute(ns)


def _docking(args: argparse.Namespace, out: Path, done: dict) -> dict:
    from models.docking import DockingParams, coarse, pair_clearances, simulate, summary
    from models.figures import plot_mechanism
    from models.lattice import Design

    params = DockingParams()
    if args.quick:
        params = coarse(params)
    sims = {p: simulate(Design.uniform(), p, params) for p in POSITIONS}
    _check_converged(sims)
    files = [plot_mechanism(sim, out / f"mechanism_{p}.png") for p, sim in sims.items()]
    return {"positions": {p: summary(sim) for p, sim in sims.items()},
            "clearances": pair_clearances(sims["upper"], sims["lower"]),
            "files": [str(f) for f in files]}


def _optimize(args: argparse.Namespace, out: Path, done: dict) -> dict:
    """The paper's random search on both positions (a reduced budget; the paper's is 4 x 64), each with a
    fresh run log: the old logs are removed first, so that a rerun into the same folder starts afresh."""
    import functools

    from models.docking import DockingParams, coarse, evaluate, mesh_spread, pair_clearances, simulate
    from models.lattice import Design
    from optimizer import ProcessExecutor, RandomSearchConfig, minimize, paper_constraints
    from puzzlebot.commands.optimize import check_half_mesh

    params = DockingParams()
    if args.quick:
        params = coarse(params)
    # The paper's budget is 4 x 64; this one fits the 15-minute demo (quadratic elements, ~10 s a solve).
    config = RandomSearchConfig(generations=1 if args.quick else 2, children=8,
                                population=4)
    constraints = paper_constraints()
    best, sims = {}, {}
    for position in POSITIONS:  # both first: a stale lower log must not outlive a failed upper search
        (out / f"{position}.jsonl").unlink(missing_ok=True)
    executor = ProcessExecutor(2)  # one pool for both positions, shut down when done
    try:
        for position in POSITIONS:
            res = minimize(functools.partial(evaluate, position=position, params=params), constraints, config,
                           seed=0, executor=executor, log_path=out / f"{position}.jsonl")
            if (why := res.nothing_succeeded()) is not None:  # and best_x is None
                raise StageFailed(f"{position}: {why}")
            best[position] = {"best_x": res.best_x, "best_value": res.best_value,
                              "best_by_generation": res.best_by_generation, "evaluations": res.evaluations}
            design = Design.from_vector(res.best_x)
            sims[position] = simulate(design, position, params)
            _check_converged({position: sims[position]})  # its clearances go into the report
            # How much of the best objective the mesh decides: designs closer than this are not ranked.
            spread = mesh_spread(design, position, params, solved=sims[position])
            best[position]["mesh_spread"] = spread["relative_spread"]
            best[position]["mesh_spread_marker_mm"] = spread["marker_spread_mm"]
            best[position]["mesh_spread_states"] = spread["states"]
            # The best against X0 at half the element size: a search on one mesh can pick a design whose
            # objective that mesh errs low on (docs/docking.md: this demo's lower best, 7.02 at 0.8 mm and
            # 16.85 at 0.4, against X0's 16.79 and 15.73).
            check = check_half_mesh(position, {"params": params}, res.best_x, Design.uniform().vector, executor)
            best[position].update({"half_mesh_mm": check["mesh_size_mm"], "half_mesh_best": check["best"],
                                   "half_mesh_x0": check["x0"]})
    finally:
        executor.close()
    return {"positions": best, "clearances": pair_clearances(sims["upper"], sims["lower"]), "files": []}


def _calibrate_args(*argv: str) -> argparse.Namespace:
    """What `puzzlebot calibrate ARGV` would parse: the CLI's own defaults, so that an option added there is
    never missing here."""
    from puzzlebot.commands import calibrate

    parser = argparse.ArgumentParser(prog="puzzlebot calibrate")
    calibrate.add_arguments(parser)
    return parser.parse_args(list(argv))


def _calibrate(args: argparse.Namespace, out: Path, done: dict) -> dict:
    """A generated specimen with the paper's defect (beams 0.1 mm thicker), compared with the nominal model."""
    from models.docking_calibration import QUICK_DATA, ModelConfig
    from puzzlebot.commands import calibrate

    data = out / "specimen.json"
    out.mkdir(parents=True, exist_ok=True)
    config = None
    if args.quick:  # linear triangles, as the other quick stages
        quick = ModelConfig.quick()
        config = out / "model_quick.toml"
        config.write_text(f"[model]\nmesh_size = {quick.mesh_size}\nelement_order = {quick.element_order}\n")
    quick_mesh = (["--mesh-size", str(QUICK_DATA["mesh_size"]), "--element-order", str(QUICK_DATA["order"])]
                  if args.quick else [])
    calibrate._synthesize(_calibrate_args("synthesize", "--effect", "beam_thickness=0.1", "--noise-mm", "0.02",
                                          "--seed", "1", "--currents", "0.2,0.3", *quick_mesh, "--out", str(data)))
    config_arg = ["--config", str(config)] if config else []
    result = {"compare": calibrate._compare(_calibrate_args("compare", "--data", str(data), *config_arg,
                                                            "--out", str(out)))}
    if not args.quick:
        result["diagnose"] = calibrate._diagnose(_calibrate_args("diagnose", "--data", str(data), "--out", str(out)))
    result["files"] = result["compare"]["files"]
    return result


def _gait_scenario(scenario: str, cycles: int, out: Path) -> dict:
    """One `puzzlebot gait` run (a process of its own): the uniform design's tabs, the model's defaults."""
    from puzzlebot.commands import gait

    ns = argparse.Namespace(scenario=scenario, cycles=cycles, period=None, current=None, ground_friction=None,
                            tab_stiffness=None, design=None, seed=0, video=None, out=out)
    return gait.run(ns)


def _gait(args: argparse.Namespace, out: Path, done: dict) -> dict:
    """The paper's locomotion test (section IV-C): `collective` and `single`, side by side in two processes."""
    import concurrent.futures

    cycles = QUICK_CYCLES if args.quick else 120
    with concurrent.futures.ProcessPoolExecutor(max_workers=2) as pool:
        futures = {sc: pool.submit(_gait_scenario, sc, cycles, out) for sc in ("collective", "single")}
        scenarios = {sc: f.result() for sc, f in futures.items()}
    return {"scenarios": scenarios, "files": [f for r in scenarios.values() for f in r["files"]]}


QUICK_CYCLES = 2
"""Gait cycles of `--quick` (the default is the paper's 120)."""

STAGES = (
    Stage("topology", _topology),
    Stage("docking", _docking),
    Stage("optimize", _optimize, needs=("docking",)),
    Stage("calibrate", _calibrate, needs=("docking",)),
    Stage("gait", _gait),
)


def _gait_row(result: dict | None) -> str | None:
    """Slip / lock height at the end per position, and which disconnected when."""
    if result is None:
        return None
    pos = result["positions"]
    slips = ", ".join(f"{p['name']} {p['slip_fraction']:.2f}" for p in pos)
    broke = [f"{p['name']} at cycle {p['disconnected_at_cycle']}" for p in pos
             if p["disconnected_at_cycle"] is not None]
    return f"slip/lock after {result['cycles']} cycles: {slips}; disconnected: {', '.join(broke) or 'none'}"


def _value(v) -> str:
    """An objective for the report, or 'failed' for a solve that did not converge (None)."""
    return "failed" if v is None else f"{v:.3f}"


def _count(groups: list) -> str:
    """'1 state' or 'N states' (`models.docking.states`)."""
    return "1 state" if len(groups) == 1 else f"{len(groups)} states"


def paper_table(done: dict, failed: Collection[str] = ()) -> list[dict]:
    """The paper's results (NOTES.md section 5) next to this run's numbers, where a stage produced them
    (`done`: stage name -> result); "failed" in the rows of the stages in `failed` (failed or skipped)."""
    dock = done.get("optimize", {}).get("clearances", {})
    cal = done.get("calibrate", {}).get("compare", {})
    gait = done.get("gait", {}).get("scenarios", {})
    opt = done.get("optimize", {}).get("positions", {})
    best = {p: [round(v, 3) for v in r["best_by_generation"]] for p, r in opt.items()}
    spread = {p: (r.get("mesh_spread"), r.get("mesh_spread_marker_mm"), r.get("mesh_spread_states"))
              for p, r in opt.items()}
    spread_text = ", mesh spread of the best: " + ", ".join(
        f"{p} {'n/a' if v is None else f'{100 * v:.1f} % ({mm:.3f} mm at the markers, {_count(groups)})'}"
        for p, (v, mm, groups) in spread.items()) if spread else ""
    spread_text += "; at half the element size, best / X0: " + ", ".join(
        f"{p} {_value(r.get('half_mesh_best'))} / {_value(r.get('half_mesh_x0'))}" for p, r in opt.items()) \
        if opt else ""
    rows = [  # quantity, the paper's value, the stage that gives this run's, this run's
        ("model vs specimen, mean marker displacement error (6 markers), mm", 0.2949, "calibrate",
         cal.get("mean_error_mm")),
        ("minimum docking clearance, upper male into lower female, mm", 1.3, "optimize",
         dock.get("upper_into_lower_mm")),
        ("minimum docking clearance, lower male into upper female, mm", 4.9, "optimize",
         dock.get("lower_into_upper_mm")),
        ("best objective by generation (Eq. 4, mm^2), upper / lower", "Fig. 6 (curves, no table)", "optimize",
         f"upper {best['upper']}, lower {best['lower']}{spread_text}" if best else None),
        ("two modules, both actuated, 120 rotation-gait cycles", "outer positions slipped about halfway; inner held",
         "gait", _gait_row(gait.get("collective"))),
        ("two modules, one actuated", "one outer position broke after 32 cycles on average; the other 3 held",
         "gait", _gait_row(gait.get("single"))),
    ]
    return [{"quantity": q, "paper": p, "this_run": "failed" if stage in failed else t} for q, p, stage, t in rows]


def write_report(out: Path, stages: list[dict], table: list[dict]) -> Path:
    """A Markdown report: the paper's table with this run's column, then each stage with its figures."""
    lines = ["# puzzlebot demo report", "", "## Results next to the paper", "",
             "| quantity | paper | this run |", "| --- | --- | --- |"]
    for row in table:
        this = row["this_run"]
        this = "not run" if this is None else (f"{this:.3g}" if isinstance(this, float) else str(this))
        lines.append(f"| {row['quantity']} | {row['paper']} | {this} |")
    lines += ["", "'failed' stands where the stage that gives a row failed or was skipped (see Stages).",
              "The clearances are those of the best designs of the optimisation stage, as the paper's",
              "are for its optimised designs. The marker error is the nominal model against a",
              "generated specimen whose beams are 0.1 mm thicker.",
              "Each best-by-generation entry is the best of that generation's new candidates. The mesh",
              "spread of a best design is its objective's (max - min) / value at 0.975 / 1 / 1.025 x the",
              "element size: designs closer than that are not ranked by the model (`docs/docking.md`).",
              "In brackets: the largest mean move of the six markers between those meshes (the measure of",
              "the paper's 0.2949 mm) and how many states they reached; two states are two buckled",
              "shapes that the objective hardly tells apart, such as a top edge buckling either way.",
              "Last, the best design and X0 solved at half the element size: a search on one mesh can",
              "pick a design that mesh errs low on, and only a finer mesh shows whether it beats X0.",
              "Through the lower position's cascade at 0.5 A one solve is one sample of the crushed",
              "states its path can reach (a millionth of the current moves the uniform design's objective",
              "by 0.6-1.9 %; `software` in summary.json names this machine and its BLAS kernels), so a",
              "lower ranking worth trusting takes means over currents within 0.1 %:",
              "`puzzlebot optimize --position lower --samples 4`.",
              "The gait rows: two docked cube modules in MuJoCo, the uniform design's tab stiffness",
              "(lattice FEM), the default rotation gait (4 s period, 0.5 A); `--quick` runs "
              f"{QUICK_CYCLES} cycles. A disconnection is a slip beyond 90 % of the lock height",
              "or the tab riding over its slot (`sim_env.metrics.disconnected`).",
              "", "## Stages", ""]
    for st in stages:
        lines.append(f"### {st['name']}: {'ok' if st['ok'] else 'FAILED'} ({st['seconds']:.1f} s)")
        if not st["ok"]:
            lines.append(f"\n{st['error']}\n")
        for f in st.get("result", {}).get("files", []):
            if str(f).endswith(".png"):
                lines.append(f"![{Path(f).stem}]({Path(f).relative_to(out)})")
        lines.append("")
    from puzzlebot.io import write_text_atomic

    return write_text_atomic(out / "report.md", "\n".join(lines))


def add_arguments(p: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    p.epilog = EPILOG
    p.add_argument("--quick", action="store_true", help="coarser meshes, fewer evaluations and cycles")
    add_output_arguments(p, default_out="runs/demo")


def run(args: argparse.Namespace) -> dict:
    from puzzlebot.io import software_record, write_json_atomic

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    done: dict[str, dict] = {}
    stages = []
    from tqdm import tqdm

    bar = tqdm(STAGES, desc="demo", unit="stage", file=sys.stderr)
    for stage in bar:
        bar.set_postfix_str(stage.name)
        t0 = time.perf_counter()
        missing = [n for n in stage.needs if n not in done]
        entry = {"name": stage.name, "ok": False, "seconds": 0.0}
        if missing:
            entry["error"] = f"skipped: needs {', '.join(missing)}, which failed"
        else:
            log.info("stage %s ...", stage.name)
            try:
                done[stage.name] = stage.run(args, out / stage.name, done)
                entry.update(ok=True, result=done[stage.name])
            except Exception as exc:  # a failed stage is reported, the others go on
                entry["error"] = f"{type(exc).__name__}: {exc}"
                log.error("stage %s failed:\n%s", stage.name, traceback.format_exc())
        entry["seconds"] = time.perf_counter() - t0
        log.info("stage %s: %s in %.1f s", stage.name, "ok" if entry["ok"] else "FAILED", entry["seconds"])
        stages.append(entry)
    table = paper_table(done, failed=[s["name"] for s in stages if not s["ok"]])
    summary = {"stages": stages, "paper_table": table, "ok": all(s["ok"] for s in stages),
               "software": software_record()}
    report = write_report(out, stages, table)
    write_json_atomic(out / "summary.json", summary)
    summary["files"] = [str(out / "summary.json"), str(report)]
    summary["_exit_code"] = 0 if summary["ok"] else 1
    return summary
