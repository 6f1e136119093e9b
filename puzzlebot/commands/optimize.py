"""`puzzlebot optimize`: the paper's inverse design (Algorithms 1-3) on a registered objective.

Writes `evaluations.jsonl` (a header, then every evaluation as it completes),
`result.json` and `convergence.png` into `--out`. `--resume` continues a run
killed at any point from its log, re-evaluating nothing that was logged.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import os
import sys

from tqdm import tqdm

from puzzlebot.commands.simulate import add_model_arguments, model_options, with_model_options

HELP = "inverse design of the lattice cell sizes with the paper's random search"

LOG_NAME = "evaluations.jsonl"

log = logging.getLogger("puzzlebot")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from optimizer.random_search import DECAYS, RandomSearchConfig
    from puzzlebot.cli import add_output_arguments

    d = RandomSearchConfig()
    parser.add_argument("--objective", default="docking",
                        help="objective name: quadratic, rastrigin, rosenbrock or docking (default: docking)")
    parser.add_argument("--position", default="upper", help="docking position: upper or lower (default: upper)")
    parser.add_argument("--generations", type=int, default=d.generations, help="G (default: %(default)s)")
    parser.add_argument("--children", type=int, default=d.children,
                        help="candidates per generation N_gen (default: %(default)s)")
    parser.add_argument("--population", type=int, default=d.population,
                        help="survivors N_pop (default: %(default)s)")
    parser.add_argument("--max-pivots", type=int, default=d.max_pivots,
                        help="K_max pivots per candidate (default: %(default)s)")
    parser.add_argument("--decay", choices=DECAYS, default=d.decay,
                        help="radius of generation g: r_max phi^-(g-1) (text) or phi^-g (algorithm)")
    parser.add_argument("--squared-radius", action="store_true",
                        help="use Algorithm 1's squared distance as r_max")
    parser.add_argument("--no-x0", action="store_true", help="do not evaluate X0 (the text's count of 256)")
    for name, what, default in (("h-lower", "row heights' lower bound", "3.5"),
                                ("h-upper", "row heights' upper bound", "8, what the sum implies"),
                                ("w-lower", "column widths' lower bound", "3.5"),
                                ("w-upper", "column widths' upper bound", "11, what the sum implies")):
        parser.add_argument(f"--{name}", type=float, default=None, help=f"{what} in mm (default: {default})")
    parser.add_argument("--current", type=float, default=None,
                        help="docking: SMA supply current, A (default: the model's, 0.5)")
    add_model_arguments(parser, prefix="docking: ")
    parser.add_argument("--contact", choices=("mid-nodes", "chords"), default="mid-nodes",
                        help="docking: self-contact on the polyline through every boundary node (default) or on "
                             "the corner chords, the contact before 2026-12-18 (docs/docking.md); a run log names "
                             "the model's revision, and one of another revision does not resume")
    parser.add_argument("--samples", type=int, default=1,
                        help="docking: each design's objective as the mean over this many currents within "
                             "+-0.1 %% of --current, the same for every design (default 1: the nominal "
                             "current). Where the lattice snaps through, single solves rank mesh artefacts; "
                             "see docs/docking.md")
    parser.add_argument("--check-half-mesh", action="store_true",
                        help="docking: after the search, solve the best design and X0 again at half the element "
                             "size and report both ('half_mesh'): a search on one mesh favours the designs that "
                             "mesh errs low on (docs/docking.md)")
    parser.add_argument("--check-wire-spread", action="store_true",
                        help="docking: after the search, solve the best design and X0 with each wire anchor moved "
                             "-/+ 0.3 mm along the tab's side in turn and report both ('wire_spread'), and under how "
                             "many of the offsets the best still beats X0: whether its gain survives the wires' "
                             "placement in a specimen (docs/docking.md)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                        help="local worker processes; 1 evaluates in this process, where a design that crashes "
                             "it (a native crash) ends the run and every resume; with 2 or more such a design is "
                             "logged 'crashed' and the run goes on (default: %(default)s)")
    parser.add_argument("--scheduler", default=None,
                        help="Dask scheduler address (tcp://host:8786): evaluate on that cluster instead")
    parser.add_argument("--timeout", type=float, default=None,
                        help="seconds per evaluation before it counts as failed; the docking model's solve "
                             "stops there too (default: none)")
    parser.add_argument("--sleep", type=float, default=0.0,
                        help="synthetic objectives sleep this long per evaluation (s), to test parallel runs")
    parser.add_argument("--resume", action="store_true", help="continue the run logged in --out")
    add_output_arguments(parser, default_out="runs/optimize")


def run(args: argparse.Namespace) -> dict:
    from optimizer.constraints import paper_constraints
    from optimizer.evaluation import ExecutorError, make_executor
    from optimizer.objectives import make_objective
    from optimizer.random_search import RandomSearchConfig, check_seed, minimize
    from puzzlebot.io import software_record, write_json_atomic

    _check_finite(args)
    config = RandomSearchConfig(generations=args.generations, children=args.children,
                                population=args.population, max_pivots=args.max_pivots, decay=args.decay,
                                squared_radius=args.squared_radius, evaluate_x0=not args.no_x0)
    if args.timeout is not None and not args.timeout > 0:
        raise ValueError(f"timeout = {args.timeout} is outside the valid range (0, inf)")
    check_seed(args.seed)  # before the output directory and the progress bar
    bounds = {k: v for k, v in (("h_lower", args.h_lower), ("h_upper", args.h_upper),
                                ("w_lower", args.w_lower), ("w_upper", args.w_upper)) if v is not None}
    constraints = paper_constraints(**bounds)
    if args.objective == "docking":
        _check_docking_bounds(constraints)
    if args.check_half_mesh and args.objective != "docking":
        raise ValueError(f"--check-half-mesh: objective = {args.objective!r} has no mesh; valid: objective = "
                         "'docking'")
    if args.check_wire_spread and args.objective != "docking":
        raise ValueError(f"--check-wire-spread: objective = {args.objective!r} has no wires; valid: objective = "
                         "'docking'")
    docking_options, run_info = _docking_options(args)
    objective = make_objective(args.objective, position=args.position, constraints=constraints,
                               sleep=args.sleep, docking_options=docking_options, timeout=args.timeout)
    out = args.out
    run_info = {"objective": args.objective, "position": args.position, "sleep": args.sleep, **run_info}
    executor = make_executor(args.workers, args.scheduler)  # refuses bad --workers before anything is made
    try:
        out.mkdir(parents=True, exist_ok=True)
        try:
            with tqdm(total=config.evaluations, desc="optimize", unit="eval", file=sys.stderr) as bar:
                res = minimize(objective, constraints, config, seed=args.seed, executor=executor,
                               log_path=out / LOG_NAME, resume=args.resume, timeout=args.timeout,
                               run_info=run_info, progress=bar)
        except ExecutorError as exc:  # the workers', not the designs': nothing of it is in the log
            log.error("%s", exc)  # after the bar has closed, on a line of its own
            return {"error": str(exc), "log": str(out / LOG_NAME), "_exit_code": 1}
        found = res.best_x is not None
        half_mesh = check_half_mesh(args.position, docking_options, res.best_x, constraints.x0(), executor,
                                    args.timeout) if args.check_half_mesh and found else None
        wires = check_wire_spread(args.position, docking_options, res.best_x, constraints.x0(), executor,
                                  args.timeout) if args.check_wire_spread and found else None
    finally:
        executor.close()
    png = _plot(res, out / "convergence.png", f"{args.objective} ({args.position}), seed {args.seed}")
    result = {
        "objective": args.objective, "position": args.position, "seed": args.seed,
        "best_x": res.best_x, "best_value": res.best_value,
        "evaluations": res.evaluations, "evaluated": res.evaluated, "failed": res.failed,
        "seconds": res.seconds, "best_by_generation": res.best_by_generation,
        "failures": res.failures, "config": dataclasses.asdict(config),
        "executor": f"dask {args.scheduler}" if args.scheduler else f"{args.workers} local workers",
        "software": software_record(),
        "files": [out / LOG_NAME, out / "result.json", png],
    }
    if "docking" in run_info:
        result["docking"] = run_info["docking"]
    if half_mesh is not None:
        result["half_mesh"] = half_mesh
    if wires is not None:
        result["wire_spread"] = wires
    write_json_atomic(out / "result.json", result)
    if not found:
        log.error("%s; best_x is null", res.nothing_succeeded())
        result["_exit_code"] = 1
        return result
    log.info("best_x = %s mm", [round(float(v), 4) for v in res.best_x])
    log.info("best_by_generation = %s", [float(f"{v:.6g}") for v in res.best_by_generation])
    return result


def _check_docking_bounds(constraints) -> None:
    """The docking model checks a design against its lattice's own bounds (`models.lattice.LatticeSpec`):
    wider ones here would make every design outside them a failed evaluation."""
    from models.lattice import LatticeSpec
    from puzzlebot.cli import UsageError

    spec = LatticeSpec()
    for g, (lo, hi), what in zip(constraints.groups, (spec.h_bounds, spec.w_bounds), ("row heights", "column widths")):
        for end, value in (("lower", g.lower), ("upper", g.upper)):
            if not lo <= value <= hi:
                raise UsageError(f"--{g.name}-{end} = {value:g}: the docking model's lattice takes {what} in "
                                 f"[{lo:g}, {hi:g}] mm; valid with --objective docking: bounds within those")


def _check_finite(args: argparse.Namespace) -> None:
    """Refuse inf and NaN in every float option: no option reads inf as "no limit", and a run log's JSON
    header cannot hold them (the run would fail writing it)."""
    from puzzlebot.cli import UsageError

    for name, value in vars(args).items():
        if isinstance(value, float) and not math.isfinite(value):
            raise UsageError(f"--{name.replace('_', '-')} = {value} is invalid; valid: a finite number")


def check_half_mesh(position: str, docking_options: dict, best_x, x0, executor, timeout: float | None = None) -> dict:
    """The best design and X0 solved with a run's docking model (`docking_options`: its `params` and
    `samples`) at half its element size, on `executor`: {'mesh_size_mm', 'best', 'x0'}, each objective
    None for a failed solve. A search on one mesh favours the designs that mesh errs low on; the demo
    makes the same check."""
    from dataclasses import replace

    from models.docking import DockingParams

    params = docking_options.get("params", DockingParams())
    fine = replace(params, mesh_size=params.mesh_size / 2)
    best, x0_value = _best_and_x0(position, docking_options, [fine], best_x, x0, executor, timeout)
    log.info("at half the element size (%g mm): best %s, X0 %s", fine.mesh_size, best, x0_value)
    return {"mesh_size_mm": fine.mesh_size, "best": best, "x0": x0_value}


def check_wire_spread(position: str, docking_options: dict, best_x, x0, executor,
                      timeout: float | None = None) -> dict:
    """The best design and X0 solved with a run's docking model, then with each wire anchor moved by -/+
    `models.docking.WIRE_TOLERANCE` along the side in turn (`wire_variants`), on `executor`:
    {'offset_mm', 'wire_offsets_mm', 'best', 'x0', 'best_wins'}, the objectives in the offsets' order (None
    for a failed solve) and the number of offsets under which the best design's objective is below X0's.
    A few tenths of a millimetre of wire placement move the objective by more than the mesh does
    (docs/docking.md), so a gain smaller than that is not one a specimen would show."""
    from models.docking import WIRE_TOLERANCE, DockingParams, wire_variants

    offsets, variants = wire_variants(docking_options.get("params", DockingParams()), WIRE_TOLERANCE)
    values = _best_and_x0(position, docking_options, variants, best_x, x0, executor, timeout)
    pairs = list(zip(values[0::2], values[1::2]))
    best, x0_values = [b for b, _ in pairs], [x for _, x in pairs]
    wins = sum(b is not None and x is not None and b < x for b, x in pairs)
    log.info("with each wire anchor moved -/+ %g mm: the best beats X0 under %d of %d", WIRE_TOLERANCE, wins,
             len(pairs))
    return {"offset_mm": WIRE_TOLERANCE, "wire_offsets_mm": offsets, "best": best, "x0": x0_values,
            "best_wins": wins}


def _best_and_x0(position: str, docking_options: dict, variants: list, best_x, x0, executor, timeout) -> list:
    """The objectives of the best design and X0 under each of `variants` (params), in that order (best, X0,
    best, X0, ...; None for a failed solve), all submitted to `executor` at once."""
    import numpy as np

    from optimizer.evaluation import OK
    from optimizer.objectives import make_objective

    each = _EachVariant([make_objective("docking", position=position, docking_options={**docking_options,
                                                                                        "params": v},
                                        timeout=timeout)
                         for v in variants])
    xs = [np.concatenate([[k], x]) for k in range(len(variants)) for x in (best_x, x0)]
    done = dict(executor.map_unordered(each, xs, timeout))
    return [done[i].value if done[i].status == OK else None for i in range(len(xs))]


class _EachVariant:
    """One objective over several variants of the model, for one batch on an executor: its argument is the
    variant's index followed by the design vector (executors pass float arrays only). Picklable."""

    def __init__(self, objectives: list):
        self.objectives = objectives

    def __call__(self, x):
        return self.objectives[int(x[0])](x[1:])


def _docking_options(args: argparse.Namespace) -> tuple[dict, dict]:
    """The docking model's keyword arguments (`models.docking.evaluate`) from --current, --mesh-size,
    --steps, --corner-size, --friction, --slip-length, --wire-offsets, --contact and --samples, and the
    run-log header entries that identify them.

    The header names the model's revision (`models.docking.REVISION`) and the options given: a log written
    by another revision of the model, or before revisions were named (2026-12-18), is refused on resume,
    for its evaluations and this run's would not be of one model.
    """
    given = {**({"current": args.current} if args.current is not None else {}), **model_options(args)}
    if not all(math.isfinite(v) for pair in given.get("wire_offsets", ()) for v in pair):
        from puzzlebot.cli import UsageError

        raise UsageError(f"--wire-offsets = {args.wire_offsets!r} is invalid; valid: finite offsets in mm")
    chords = {"contact": args.contact} if args.contact != "mid-nodes" else {}
    samples = {"samples": args.samples} if args.samples != 1 else {}
    if args.objective != "docking":
        if given or chords or samples:
            flags = ", ".join("--" + k.replace("_", "-") for k in {**given, **chords, **samples})
            raise ValueError(f"{flags}: objective = {args.objective!r} takes no model options; valid: "
                             "objective = 'docking'")
        return {}, {}
    import importlib

    from optimizer.objectives import DOCKING_MISSING

    try:
        docking = importlib.import_module("models.docking")
    except ImportError as exc:
        raise ValueError(DOCKING_MISSING) from exc
    # A models.docking with only an `evaluate` (a plugged-in model) names no revision.
    revision = getattr(docking, "REVISION", None)
    header = {"docking": {"revision": revision, **given, **chords, **samples}}
    if not (given or chords or samples):
        return {}, header  # the model's defaults: any models.docking with an `evaluate` will do
    from dataclasses import replace

    docking.check_samples(args.samples)  # a bad count fails before any evaluation
    params = with_model_options(replace(docking.DockingParams(), contact_mid_nodes=not chords), given)
    if "wire_offsets" in given:  # an anchor off the tab is refused here, not by every evaluation
        from models.lattice import Design
        from models.mechanism import build_mechanism

        build_mechanism(Design.uniform(params.mechanism.lattice), args.position, params.mechanism)
    return {"params": params, "samples": args.samples}, header


def _plot(res, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from fem.io import save_figure

    values = np.array([p.value for p in res.history])
    gens = np.array([p.generation for p in res.history])
    ok = np.isfinite(values)
    fig, ax = plt.subplots(figsize=(6, 4))
    n = np.arange(1, len(values) + 1)
    ax.scatter(n[ok], values[ok], c=gens[ok], s=8, cmap="viridis", label="evaluations")
    ax.step(n, res.best_so_far(), where="post", color="k", label="best so far")
    if np.any(~ok):
        ax.scatter(n[~ok], np.full((~ok).sum(), np.nanmax(values[ok]) if ok.any() else 1.0),
                   marker="x", color="r", s=14, label="failed")
    if ok.any() and np.all(values[ok] > 0):
        ax.set_yscale("log")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("objective")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)
