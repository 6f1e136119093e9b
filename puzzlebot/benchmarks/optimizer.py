"""`puzzlebot bench optimizer`: the paper's random search against standard optimisers.

Every method gets the same budget (256 evaluations, the paper's 4 x 64) on the
same feasible set, over many seeds, on the synthetic suite (known optimum 0)
and on the docking objective when `models.docking` exists. Reported: median and
inter-quartile range of the best value after 64, 128 and 256 evaluations, a
convergence PNG (median and IQR band of the best so far, one panel per
objective), seconds per run, and the wall time of one generation through each
executor with a slow objective.

Each seed of a synthetic function is its own instance: the optimum `x_opt` is
drawn uniformly from the feasible set, because one fixed optimum would favour
whichever method happens to start near it (and so did a pull of it toward X0,
used until 2026-12-22). Seed `s` of every method meets the same instance.

`random_search` is the paper's method with the defaults of
`RandomSearchConfig` (8 survivors, radius `r_max phi^-(g-1)`);
`random_search_pop1` keeps one survivor, since the paper does not give
`N_pop`; `random_search_phi_g` decays the radius as `r_max phi^-g`
(Algorithms 2-3 as printed).

The paper's method evaluates X0 first (Algorithm 1 line 6); its curve counts
that as evaluation 1, so "after 256" is X0 plus 255 children.
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np

HELP = "random search (Algorithms 1-3) vs CMA-ES, DE, uniform sampling, Nelder-Mead at equal budget"
REPEATS = 3
REPEATS_HELP = ("timed runs of the executor case (serial, process pool, Dask, in turns, after one untimed round); "
                "the methods' runs are the seeds, after one untimed call each")
EXTRA_PACKAGES = ("cma", "dask", "distributed")

BUDGET = 256
CHECKPOINTS = (64, 128, 256)
PAPER = "random_search"

log = logging.getLogger("puzzlebot")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from puzzlebot.commands.bench import int_at_least

    parser.add_argument("--seeds", type=int_at_least(1), default=20,
                        help="seeds per method and objective (default: 20)")
    parser.add_argument("--docking-seeds", type=int_at_least(1), default=3,
                        help="seeds per method on the docking objective, a simulation each (default: 3)")
    parser.add_argument("--skip-executor-timings", action="store_true",
                        help="do not time the serial, process-pool and Dask executors")
    parser.add_argument("--objectives", nargs="+", default=None,
                        help="objectives to run (default: the synthetic suite, and docking if available: "
                             "7 methods x --docking-seeds x 256 docking solves, about 15 hours on two cores at "
                             "10 s a solve; --objectives quadratic rastrigin rosenbrock runs in minutes)")


def run(args: argparse.Namespace) -> dict:
    from optimizer.baselines import METHODS
    from optimizer.constraints import paper_constraints
    from optimizer.objectives import DOCKING_MISSING, SYNTHETIC_KINDS, docking_available, make_objective
    from optimizer.random_search import RandomSearchConfig, minimize

    from puzzlebot.cli import UsageError

    constraints = paper_constraints()
    notes = []
    names = list(args.objectives or SYNTHETIC_KINDS)
    if args.objectives is None:
        if docking_available():
            names.append("docking")
        else:
            notes.append(f"docking skipped: {DOCKING_MISSING}")
    for name in names:
        try:
            make_objective(name, constraints=constraints)  # rejects unknown names before any run
        except ValueError as exc:
            raise UsageError(f"--objectives {name}: {exc}") from None
    if "docking" in names:
        import logging

        n_methods = 3 + len(METHODS)  # the paper's search in its three variants, and the baselines
        solves = n_methods * args.docking_seeds * BUDGET
        logging.getLogger("puzzlebot").warning(
            "bench optimizer: %d docking solves (%d methods x %d seeds x %d), hours at about 10 s a solve; "
            "--objectives quadratic rastrigin rosenbrock for the synthetic suite alone",
            solves, n_methods, args.docking_seeds, BUDGET)

    def paper(config):
        def fn(f, c, budget, seed):
            res = minimize(f, c, config, seed=seed)
            return np.array([p.value for p in res.history])[:budget]
        return fn

    def baseline(fn):
        return lambda f, c, budget, seed: fn(f, c, budget, seed).values

    # N_pop is not in the paper: the default 8 and the elitist 1 show how much it
    # matters; "phi_g" is the radius decay of Algorithms 2-3 as printed.
    methods = {PAPER: paper(RandomSearchConfig()), f"{PAPER}_pop1": paper(RandomSearchConfig(population=1)),
               f"{PAPER}_phi_g": paper(RandomSearchConfig(decay="algorithm")),
               **{k: baseline(v) for k, v in METHODS.items()}}
    curves: dict[str, dict[str, np.ndarray]] = {m: {} for m in methods}
    seconds: dict[str, list[float]] = {m: [] for m in methods}
    objectives = names
    # One untimed call of each method first, on a synthetic instance (cheap even when docking is benchmarked):
    # a method's first call carries its imports and set-up (CMA-ES: ~10x a warm run).
    warm = _instance(next((n for n in names if n != "docking"), SYNTHETIC_KINDS[0]), constraints, 0)
    for fn in methods.values():
        fn(warm, constraints, BUDGET, 0)
    for obj_name in names:
        rows = {m: [] for m in methods}
        # The methods take turns on each seed, so that a load that comes and goes falls on all of them.
        for seed in range(args.docking_seeds if obj_name == "docking" else args.seeds):
            f = _instance(obj_name, constraints, seed)
            for m, fn in methods.items():
                t0 = time.perf_counter()
                values = fn(f, constraints, BUDGET, seed)
                seconds[m].append(time.perf_counter() - t0)
                rows[m].append(np.minimum.accumulate(values))
        for m in methods:
            curves[m][obj_name] = np.array(rows[m])
            log.info("%s on %s: median best after %d = %.4g", m, obj_name, BUDGET,
                     np.median(curves[m][obj_name][:, -1]))

    per_objective = {o: {m: _stats(curves[m][o]) for m in methods} for o in objectives}
    out_methods = {}
    for m in methods:
        pooled = np.concatenate([curves[m][o] for o in objectives])
        entry = _stats(pooled)
        entry["per_objective"] = {o: per_objective[o][m] for o in objectives}
        entry["median_seconds_per_run"] = float(np.median(seconds[m]))
        entry["seconds_per_run_all"] = seconds[m]
        # Per run, against the paper's method on the same instance in the same turn; the median of the ratios.
        entry[f"seconds_per_run_over_{PAPER}"] = float(np.median(np.array(seconds[m]) / np.array(seconds[PAPER])))
        entry["mean_rank_at_256"] = float(np.mean([_ranks(per_objective[o])[m] for o in objectives]))
        out_methods[m] = entry
    summary = {o: {"ranking_at_256": sorted(methods, key=lambda m: per_objective[o][m]["median_best_at_256"]),
                   f"{PAPER}_rank_at_256": _ranks(per_objective[o])[PAPER]} for o in objectives}

    args.out.mkdir(parents=True, exist_ok=True)
    png = _plot(curves, list(objectives), args.out / "convergence.png")
    executors = {} if args.skip_executor_timings else _executor_timings(constraints, args.repeats)
    if "docking" in names:
        executors["docking_paper_run_seconds"] = _docking_paper_run(constraints)
        executors["docking_paper_run_target_seconds"] = 180.0
    result = {
        "methods": out_methods, "objectives": summary, "seeds": args.seeds,
        "timing": "seconds per run: every seed of every objective timed, the methods in turns on each seed, "
                  "after one untimed call of each method",
        "docking_seeds": args.docking_seeds if "docking" in names else 0, "budget": BUDGET,
        "checkpoints": list(CHECKPOINTS), "executors": executors, "notes": notes,
        "table": _table(per_objective),
        "pooled": "methods[NAME] statistics pool all objectives and seeds; per_objective has each objective",
        "files": [png],
    }
    log.info("\n%s", result["table"])
    return result


def _instance(name: str, constraints, seed: int):
    from dataclasses import replace

    from optimizer.baselines import sample_uniform
    from optimizer.objectives import Synthetic, make_objective

    f = make_objective(name, constraints=constraints)
    if not isinstance(f, Synthetic):
        return f
    # The optimum drawn uniformly from the feasible set. It had been pulled 20 % toward X0, which favoured
    # the methods that start there (random search, CMA-ES, Nelder-Mead): on rastrigin random search went
    # from 3rd to last without the pull (the optimizer review, 10 seeds).
    u = sample_uniform(constraints, np.random.default_rng([20261213, seed]))
    return replace(f, x_opt=tuple(constraints.repair(u).tolist()))


def _stats(rows: np.ndarray) -> dict:
    out = {}
    for k in CHECKPOINTS:
        q25, q50, q75 = np.percentile(rows[:, k - 1], [25, 50, 75])
        out[f"median_best_at_{k}"] = float(q50)
        out[f"q25_best_at_{k}"] = float(q25)
        out[f"q75_best_at_{k}"] = float(q75)
    return out


def _ranks(stats_by_method: dict) -> dict:
    order = sorted(stats_by_method, key=lambda m: stats_by_method[m]["median_best_at_256"])
    return {m: order.index(m) + 1 for m in stats_by_method}


def _table(per_objective: dict) -> str:
    lines = ["| objective | method | " + " | ".join(f"best@{k} median [IQR]" for k in CHECKPOINTS) + " |",
             "|---|---|" + "---|" * len(CHECKPOINTS)]
    for o, by_method in per_objective.items():
        for m, s in by_method.items():
            cells = [f"{s[f'median_best_at_{k}']:.3g} [{s[f'q25_best_at_{k}']:.3g}, {s[f'q75_best_at_{k}']:.3g}]"
                     for k in CHECKPOINTS]
            lines.append(f"| {o} | {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _plot(curves, objectives, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fem.io import save_figure

    fig, axes = plt.subplots(1, len(objectives), figsize=(4.5 * len(objectives), 4), squeeze=False)
    n = np.arange(1, BUDGET + 1)
    for ax, o in zip(axes[0], objectives):
        for m in curves:
            rows = curves[m][o]
            q25, q50, q75 = np.percentile(rows, [25, 50, 75], axis=0)
            (line,) = ax.plot(n, q50, lw=2 if m.startswith(PAPER) else 1.2, label=m,
                              ls="--" if m.startswith(PAPER) and m != PAPER else "-")
            ax.fill_between(n, q25, q75, color=line.get_color(), alpha=0.15)
        if all(np.all(curves[m][o] > 0) for m in curves):
            ax.set_yscale("log")
        seeds = len(next(iter(curves.values()))[o])  # --docking-seeds for docking, --seeds for the others
        ax.set_title(f"{o} (median, IQR over {seeds} seeds)")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("best so far")
        for k in CHECKPOINTS:
            ax.axvline(k, color="0.8", lw=0.8, zorder=0)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)


def _docking_paper_run(constraints) -> float:
    """Wall time of one paper-size run (4 x 64 + X0) on docking, upper position, 2 local workers."""
    from optimizer.evaluation import ProcessExecutor
    from optimizer.objectives import make_objective
    from optimizer.random_search import RandomSearchConfig, minimize

    pool = ProcessExecutor(2)
    try:
        return minimize(make_objective("docking", "upper", constraints), constraints, RandomSearchConfig(),
                        seed=0, executor=pool).seconds
    finally:
        pool.close()


def _executor_timings(constraints, repeats: int) -> dict:
    """Wall time of a 2 x 16 run with a 20 ms objective through each executor, the executors in turns
    (one untimed round first), and the speedups over the serial run from the same repeats."""
    from optimizer.evaluation import DaskExecutor, ProcessExecutor, SerialExecutor
    from optimizer.objectives import Synthetic
    from optimizer.random_search import RandomSearchConfig, minimize
    from puzzlebot.timing import interleaved_medians

    config = RandomSearchConfig(generations=2, children=16, population=2)
    f = Synthetic("quadratic", constraints=constraints, sleep=0.02)
    out = {"case": f"{config.evaluations} evaluations of a 20 ms objective (2 generations x 16 + X0)",
           "repeats": repeats, "warmup": 1}
    best = {}

    def case(name, executor):
        def go():
            best[name] = minimize(f, constraints, config, seed=0, executor=executor).best_value
        return go

    from dask import distributed

    logging.getLogger("distributed").setLevel(logging.WARNING)  # its INFO lines would drown the table
    pool = ProcessExecutor(2)
    try:
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=":0") as cluster, distributed.Client(cluster) as client:
            medians = interleaved_medians({"serial": case("serial", SerialExecutor()),
                                           "process_pool_2": case("process_pool_2", pool),
                                           "dask_local_2": case("dask_local_2", DaskExecutor(client))}, repeats)
    finally:
        pool.close()
    for name, t in medians.items():
        out[f"{name}_seconds"] = t
    out["process_pool_2_speedup"] = medians["serial"] / medians["process_pool_2"]
    out["dask_local_2_speedup"] = medians["serial"] / medians["dask_local_2"]
    out["same_best_everywhere"] = len(set(best.values())) == 1
    return out
