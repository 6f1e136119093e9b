"""Inverse design of one docking position: the paper's constraint-aware random search (Algorithms 1-3).

Problem (paper section III-C, Eq. 4-5): find the lattice row heights h1..h3
and column widths w1..w5 (sums 15 and 25 mm, each at least 3.5 mm) whose SMA
actuation turns the male tab's sides vertical, i.e. minimises Eq. 4. The
objective is the docking FEM (`models.docking.evaluate`), evaluated in a
process pool; each evaluation is appended to the run log (--out/search.jsonl,
JSON lines) as it completes, and `--resume` continues a killed run from it,
evaluating only what is not logged. A run without `--resume` into a folder
that holds a log stops at once and says to pass `--resume` or choose another
--out. The paper's budget is 4 generations x 64 children; the default here is
2 x 8. No reference optimum exists; the run checks that the best design beats
the uniform one it starts from.

    python3 examples/optimize_docking.py --position lower --out runs/example-optimize [--smoke] [--resume]
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

from models.docking import DockingParams, coarse, evaluate, simulate
from models.figures import plot_mechanism
from models.lattice import Design
from optimizer import ProcessExecutor, RandomSearchConfig, minimize, paper_constraints


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--position", choices=("upper", "lower"), default="lower")
    p.add_argument("--generations", type=int, default=2)
    p.add_argument("--children", type=int, default=8)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("runs/example-optimize"))
    p.add_argument("--smoke", action="store_true", help="coarse mesh, one small generation")
    p.add_argument("--resume", action="store_true", help="continue the run logged in --out/search.jsonl")
    args = p.parse_args(argv)
    params = DockingParams()
    generations, children = args.generations, args.children
    if args.smoke:
        params, generations, children = coarse(params), 1, 4
    args.out.mkdir(parents=True, exist_ok=True)
    objective = functools.partial(evaluate, position=args.position, params=params)
    executor = ProcessExecutor(args.workers)
    try:
        res = minimize(objective, paper_constraints(),
                       RandomSearchConfig(generations=generations, children=children, population=4),
                       seed=0, executor=executor, log_path=args.out / "search.jsonl", resume=args.resume)
    except ValueError as exc:  # the log's: it holds another run, or none to resume; the message says which
        p.exit(2, f"{p.prog}: error: {exc}\n")
    finally:
        executor.close()
    if (why := res.nothing_succeeded()) is not None:
        raise SystemExit(why)
    uniform = res.best_by_generation[0]  # generation 0 is the uniform design X0 alone
    best = Design.from_vector(res.best_x)
    print(f"{args.position}: uniform design {uniform:.3f} mm^2 -> best {res.best_value:.3f} mm^2 "
          f"({best}) after {res.evaluations} evaluations; best by generation {res.best_by_generation}")
    plot_mechanism(simulate(best, args.position, params), args.out / f"best_{args.position}.png")
    (args.out / "best.json").write_text(json.dumps({"design": str(best), "objective": res.best_value,
                                                    "uniform_objective": uniform,
                                                    "best_by_generation": res.best_by_generation}, indent=1))
    if not res.best_value < uniform:
        raise SystemExit("the search did not improve on the uniform design it starts from")


if __name__ == "__main__":
    main()
