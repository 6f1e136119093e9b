"""The paper's optimiser: constraint-aware random search with golden-ratio radius decay.

Algorithm 2 (`generate_candidate`) walks from a parent by random pivots that
keep every sum and every bound, until a random target distance is reached;
Algorithm 3 (`remove_redundant`) keeps the best points that are not too close
to a better one; Algorithm 1 (`minimize`) runs generations of children around
the survivors.

The paper contradicts itself in places (NOTES.md section 4); each reading is an
option of `RandomSearchConfig`:

- `decay`: `"text"` (default) gives generation `g` the radius
  `r_max phi^-(g-1)`, as section III-C says: generation 1 searches the whole
  feasible set ("to ensure that all feasible solutions are reachable"), and
  Algorithm 3's `r_next = r_max phi^-g` is then the radius of the next
  generation. `"algorithm"` is Algorithms 2-3 as printed, `r_max phi^-g` from
  `g = 1`. Algorithm 3 uses `r_max phi^-g` in both.
- `squared_radius`: `False` (default) uses the distance `max ||x - x0||` as
  `r_max`, which is a length like the pivot distances it bounds; `True` uses
  the squared distance that Algorithm 1 line 4 prints (mm^2 used as mm).
- `population`: `N_pop`, not given in the paper; 8 survivors give each an even
  number of children (8 of 64), as the text asks.
- `evaluate_x0`: Algorithm 1 line 6 evaluates `X0` (default, one evaluation
  more than the text's 4 x 64 = 256); `False` follows the text's count.

Randomness: candidate `(g, k)` draws from its own generator seeded by
`(seed, g, k)`, and candidates are made before any is evaluated, so a run is
the same whichever executor evaluates it and in whatever order the results
arrive. Ties in value are broken by age (survivors first), then by index.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from optimizer.constraints import TOLERANCE, Constraints
from optimizer.evaluation import EvalResult, RunLog, SerialExecutor, result_from_record

INV_PHI = 2.0 / (1.0 + math.sqrt(5.0))
"""Inverse golden ratio, the radius decay per generation."""

DECAYS = ("text", "algorithm")


@dataclass(frozen=True)
class RandomSearchConfig:
    """Options of Algorithm 1 (see the module docstring for the paper's readings)."""

    generations: int = 4
    """`G`, number of generations."""
    children: int = 64
    """`N_gen`, candidates per generation."""
    population: int = 8
    """`N_pop`, most survivors kept by Algorithm 3."""
    max_pivots: int = 500
    """`K_max`, most pivots tried per candidate (Algorithm 2)."""
    target_fraction: float = 0.95
    """Algorithm 2 stops once the distance reaches this fraction of its target."""
    decay: str = "text"
    """`"text"`: radius `r_max phi^-(g-1)`; `"algorithm"`: `r_max phi^-g`."""
    squared_radius: bool = False
    """Use the squared distance of Algorithm 1 line 4 as `r_max`."""
    evaluate_x0: bool = True
    """Evaluate `X0` first (Algorithm 1 line 6), as generation 0."""

    def __post_init__(self):
        # Plain int, float and bool, so that the fields go into a run log's JSON header as they are.
        for name in ("generations", "children", "population", "max_pivots"):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ValueError(f"{name} = {value!r} is outside the valid range: integers in [1, inf)")
            object.__setattr__(self, name, int(value))
        for name in ("squared_radius", "evaluate_x0"):
            value = getattr(self, name)
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{name} = {value!r} is invalid; valid: True or False")
            object.__setattr__(self, name, bool(value))
        fraction = self.target_fraction
        if (isinstance(fraction, (bool, np.bool_)) or not isinstance(fraction, (int, float, np.integer, np.floating))
                or not 0.0 < fraction <= 1.0):
            raise ValueError(f"target_fraction = {fraction!r} is outside the valid range (0, 1]")
        object.__setattr__(self, "target_fraction", float(fraction))
        if self.decay not in DECAYS:
            raise ValueError(f"decay = {self.decay!r} is not one of {DECAYS}")

    @property
    def evaluations(self) -> int:
        """Evaluations of a full run."""
        return self.generations * self.children + int(self.evaluate_x0)

    def radius(self, r_max: float, generation: int) -> float:
        """Search radius of `generation` (1-based)."""
        power = generation - 1 if self.decay == "text" else generation
        return r_max * INV_PHI ** power


@dataclass(frozen=True, eq=False)
class Point:
    """An evaluated design."""

    x: np.ndarray
    value: float
    generation: int
    index: int
    ok: bool = True


@dataclass(frozen=True)
class SearchResult:
    """Outcome of `minimize`."""

    best_x: np.ndarray | None
    """The best successful design; None if none succeeded (`best_value` is then inf, and
    `nothing_succeeded()` says why)."""
    best_value: float
    evaluations: int
    """Evaluations the run consists of (logged ones included)."""
    evaluated: int
    """Evaluations made by this call (fewer than `evaluations` after a resume)."""
    failed: int
    seconds: float
    """Wall time of this call, s (after a resume, the logged evaluations' time is not in it)."""
    best_by_generation: list[float]
    """Best value among each generation's candidates (generation 0 is X0)."""
    history: list[Point] = field(repr=False)
    """Every evaluation in (generation, index) order."""
    failures: list[dict] = field(repr=False)
    survivors: list[list[tuple[int, int]]] = field(repr=False)
    """(generation, index) of the survivors after each generation (Algorithm 3)."""

    def best_so_far(self) -> np.ndarray:
        """Best value after each evaluation, in (generation, index) order."""
        return np.minimum.accumulate([p.value for p in self.history])

    def nothing_succeeded(self) -> str | None:
        """None if some evaluation succeeded, else why there is no best: 'no evaluation succeeded: all N
        failed (the first: REASON)', the first line of the first failure's reason."""
        if self.failed < self.evaluations:
            return None
        reason = (self.failures[0]["reason"].splitlines() or [""])[0]
        return f"no evaluation succeeded: all {self.evaluations} failed (the first: {reason})"


def generate_candidate(constraints: Constraints, parent: np.ndarray, radius: float,
                       rng: np.random.Generator, max_pivots: int = 500,
                       target_fraction: float = 0.95) -> np.ndarray:
    """Algorithm 2: random pivots from `parent` to a distance up to `radius`.

    The target distance is `radius * Uniform(0, 1)`. A pivot picks a group, a
    variable `i` and a direction, moves `x[i]` by `U` drawn uniformly up to the
    largest step the bounds allow (`min(s_u[i], min(s_l[-i]) (size - 1))` going
    up) and moves the group's other variables by `-U / (size - 1)` each, which
    keeps the sum; a pivot that would overshoot the target distance is undone.
    Round-off is repaired after every pivot, so the bounds hold exactly and the
    sums to a few ulps.
    """
    # Groups have a handful of variables: plain Python floats are several
    # times faster here than numpy arrays of length 3-5.
    groups = constraints.groups
    slices = constraints.slices
    parent = np.asarray(parent, dtype=float)
    target = radius * rng.uniform(0.0, 1.0)
    draws = rng.random((max_pivots, 4))  # group, direction, variable, step fraction
    xs = [parent[s].tolist() for s in slices]
    ps = [list(v) for v in xs]
    d2 = [0.0] * len(groups)  # squared distance to the parent, per group
    r_current = 0.0
    for k in range(max_pivots):
        if r_current >= target_fraction * target:
            break
        u_group, u_dir, u_var, u_step = draws[k]
        j = int(u_group * len(groups))
        g, xj = groups[j], xs[j]
        n = g.size
        i = int(u_var * n)
        others = [xj[m] for m in range(n) if m != i]
        if u_dir < 0.5:
            u_max = min(g.upper - xj[i], (min(others) - g.lower) * (n - 1))
            step = u_step * max(u_max, 0.0)
        else:
            u_max = min(xj[i] - g.lower, (g.upper - max(others)) * (n - 1))
            step = -u_step * max(u_max, 0.0)
        trial = [v - step / (n - 1) for v in xj]
        trial[i] = xj[i] + step
        trial = _repair_list(trial, g)
        d2_trial = sum((a - b) ** 2 for a, b in zip(trial, ps[j]))
        r_new = math.sqrt(sum(d2[m] for m in range(len(groups)) if m != j) + d2_trial)
        if r_new <= target:
            xs[j], d2[j], r_current = trial, d2_trial, r_new
    return np.concatenate([np.array(v) for v in xs])


def _repair_list(x: list[float], g) -> list[float]:
    # Bounds exactly, sum back to the total; numpy only when round-off needs it.
    # Drift is kept a thousand times below TOLERANCE, so it never accumulates to it.
    if min(x) >= g.lower and max(x) <= g.upper and abs(math.fsum(x) - g.total) <= 1e-3 * TOLERANCE:
        return x
    return g.repair(np.array(x)).tolist()


def remove_redundant(ranked: list[Point], radius: float, population: int) -> list[Point]:
    """Algorithm 3: walk `ranked` (best first) and keep a point unless one already
    kept lies closer than `radius`; stop at `population` points."""
    kept: list[Point] = []
    for p in ranked:
        if all(np.linalg.norm(p.x - q.x) >= radius for q in kept):
            kept.append(p)
            if len(kept) == population:
                break
    return kept


def candidates_of_generation(constraints: Constraints, config: RandomSearchConfig, seed: int,
                             generation: int, parents: list[np.ndarray], r_max: float) -> list[np.ndarray]:
    """Algorithm 1 lines 9-14: `children` candidates spread over `parents`
    (the first `children mod len(parents)` parents get one more)."""
    per, extra = divmod(config.children, len(parents))
    radius = config.radius(r_max, generation)
    out = []
    for i, p in enumerate(parents):
        for _ in range(per + (i < extra)):
            rng = np.random.default_rng([seed, generation, len(out)])
            out.append(generate_candidate(constraints, p, radius, rng, config.max_pivots,
                                          config.target_fraction))
    return out


def minimize(objective: Callable, constraints: Constraints, config: RandomSearchConfig = RandomSearchConfig(),
             seed: int = 0, executor=None, log_path: str | Path | None = None, resume: bool = False,
             timeout: float | None = None, run_info: dict | None = None, progress=None) -> SearchResult:
    """Algorithm 1: minimise `objective(x)` over the feasible set of `constraints`.

    executor: evaluates each generation (default `SerialExecutor()`); the
    caller closes it. log_path: JSON-lines log of every evaluation; with
    `resume`, logged evaluations are reused (their `x` must match the
    regenerated candidate) and only the others are evaluated. run_info: extra
    header entries that identify the run (objective name and options), checked
    on resume. timeout: seconds per evaluation. progress: a tqdm-like object
    (`update(n)`) advanced once per evaluation.

    A failed or timed-out evaluation has value inf: it ranks last and never
    survives (a design the simulator cannot evaluate is no parent); if a whole
    generation fails, the next one searches around the same parents again.
    """
    check_seed(seed)
    if timeout is not None and (isinstance(timeout, (bool, np.bool_))
                                or not isinstance(timeout, (int, float, np.integer, np.floating))
                                or not 0 < timeout < math.inf):
        raise ValueError(f"timeout = {timeout!r} is outside the valid range: None or seconds in (0, inf)")
    timeout = None if timeout is None else float(timeout)
    t0 = time.perf_counter()
    executor = executor or SerialExecutor()
    r_max = constraints.r_max(squared=config.squared_radius)
    x0 = constraints.x0()
    log, done = None, {}
    if log_path is not None:
        header = {"config": dataclasses.asdict(config), "seed": int(seed),
                  "constraints": constraints.describe(), "timeout": timeout, **(run_info or {})}
        log = RunLog(log_path, header)
        done = log.open(resume)
    try:
        state = _Run(objective, executor, log, done, timeout, progress)

        population: list[Point] = []
        by_generation: list[float] = []
        kept: list[list[tuple[int, int]]] = []
        if config.evaluate_x0:
            first = state.evaluate(0, [x0])
            by_generation.append(first[0].value)
            population = [p for p in first if p.ok]  # a failed X0 is no survivor, though still the first parent
        parents = [p.x for p in population] or [x0]
        for g in range(1, config.generations + 1):
            cands = candidates_of_generation(constraints, config, seed, g, parents, r_max)
            evaluated = state.evaluate(g, cands)
            by_generation.append(min(p.value for p in evaluated))
            # P u C, sorted by value; the sort is stable, so ties keep survivors first.
            ranked = sorted((p for p in population + evaluated if p.ok), key=lambda p: p.value)
            survivors = remove_redundant(ranked, r_max * INV_PHI ** g, config.population)
            if survivors:  # if every evaluation failed, search around the same parents again
                population = survivors
                parents = [p.x for p in population]
            kept.append([(p.generation, p.index) for p in population])

        history = state.history
        ok = [p for p in history if p.ok]
        best = min(ok, key=lambda p: p.value) if ok else None
        return SearchResult(
            best_x=best.x if best else None, best_value=best.value if best else math.inf,
            evaluations=len(history), evaluated=state.evaluated, failed=len(history) - len(ok),
            seconds=time.perf_counter() - t0, best_by_generation=by_generation, history=history,
            failures=state.failures, survivors=kept)
    finally:
        if log is not None:
            log.close()


def check_seed(seed) -> None:
    """Refuse a seed that is not an integer >= 0 (a bool, a float, a negative one), for every search method:
    numpy and cma would each take a negative seed their own way (cma's 0 seeds from the clock)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r} is outside the valid range: integers in [0, inf)")


class _Run:
    """Evaluation bookkeeping of one `minimize` call: log, resume, history."""

    def __init__(self, objective, executor, log, done, timeout, progress):
        self.objective, self.executor, self.log, self.done = objective, executor, log, done
        self.timeout, self.progress = timeout, progress
        self.history: list[Point] = []
        self.failures: list[dict] = []
        self.evaluated = 0

    def evaluate(self, generation: int, xs: list[np.ndarray]) -> list[Point]:
        results: dict[int, EvalResult] = {}
        todo = []
        for k, x in enumerate(xs):
            rec = self.done.get((generation, k))
            if rec is None:
                todo.append(k)
                continue
            logged = np.array(rec["x"], dtype=float)
            if logged.shape != x.shape or not np.array_equal(logged, x):
                raise ValueError(f"log {self.log.path}: evaluation {(generation, k)} has x = {rec['x']}, "
                                 f"but this run regenerates x = {x.tolist()}; the log belongs to another "
                                 "run or another version of the optimiser")
            results[k] = result_from_record(rec)
        if self.progress is not None and len(results):
            self.progress.update(len(results))
        for j, res in self.executor.map_unordered(self.objective, [xs[k] for k in todo], self.timeout):
            k = todo[j]
            results[k] = res
            self.evaluated += 1
            if self.log is not None:
                self.log.append(generation, k, xs[k], res)
            if self.progress is not None:
                self.progress.update(1)
        points = []
        for k, x in enumerate(xs):
            res = results[k]
            points.append(Point(x, res.value, generation, k, res.ok))
            if not res.ok:
                self.failures.append({"generation": generation, "index": k, "status": res.status,
                                      "reason": res.reason})
        self.history.extend(points)
        return points
