"""Algorithms 1-3: feasibility of every candidate, convergence, determinism, failures, survivor spacing, elitism."""

import json
import math
import re
import time

import numpy as np
import pytest

from optimizer.constraints import TOLERANCE, paper_constraints
from optimizer.evaluation import make_executor
from optimizer.objectives import PAPER_OPTIMUM, SYNTHETIC_KINDS, make_objective
from optimizer.random_search import (INV_PHI, Point, RandomSearchConfig, generate_candidate, minimize,
                                     remove_redundant)

SMALL = RandomSearchConfig(generations=4, children=16, population=4)


def _exactly_feasible(c, x):
    """Bounds without tolerance, sums to 1e-9."""
    return (np.all(x >= c.lower) and np.all(x <= c.upper)
            and np.all(np.abs(c.equality_matrix @ x - c.totals) <= 1e-9))


@pytest.mark.parametrize("bounds", [{}, dict(h_lower=4.0, w_lower=4.0, h_upper=6.0, w_upper=6.5),
                                    dict(h_lower=4.9, w_lower=1.0, w_upper=5.1)])
def test_long_pivot_walks_keep_the_sums_and_the_bounds_exactly(bounds):
    c = paper_constraints(**bounds)
    rng = np.random.default_rng(3)
    for k in range(10):
        parent = generate_candidate(c, c.x0(), c.r_max(), rng, max_pivots=200)
        # Target 1.0 is rarely reached, so these walks run all 3000 pivots,
        # ending on or next to the bounds where round-off bites.
        x = generate_candidate(c, parent, 2 * c.r_max(), rng, max_pivots=3000, target_fraction=1.0)
        assert _exactly_feasible(c, x)
        assert np.linalg.norm(x - parent) <= 2 * c.r_max()
    assert TOLERANCE == 1e-9


def test_a_candidate_stays_within_its_radius_and_moves():
    c = paper_constraints()
    rng = np.random.default_rng(0)
    radius = 0.7
    d = [np.linalg.norm(generate_candidate(c, c.x0(), radius, rng) - c.x0()) for _ in range(200)]
    assert max(d) <= radius
    assert np.median(d) > 0.2 * radius  # the target is radius * U(0, 1), most are reached


def test_the_distance_walked_is_the_radius_times_a_uniform_draw():
    """Algorithm 2 line 4: the target distance is radius * Uniform(0, 1), reached to within its last 5 %
    (`target_fraction`), so distance / radius is distributed close to U(0, 1). Kolmogorov-Smirnov against
    U(0, 1): the largest gap between the two distribution functions, measured 0.055 over 400 walks (about
    0.03 from the last 5 % and 0.068 from sampling at 5 %); walking to the radius itself gives 0.95."""
    from scipy.stats import kstest

    c = paper_constraints()
    rng = np.random.default_rng(5)
    radius = 0.7 * c.r_max()
    ratios = [np.linalg.norm(generate_candidate(c, c.x0(), radius, rng) - c.x0()) / radius for _ in range(400)]
    assert kstest(ratios, "uniform").statistic < 0.12


def test_a_pivot_picks_its_group_and_its_variable_uniformly():
    """Algorithm 2 lines 13-14: the group and the variable of each pivot uniform. One pivot a walk, toward a
    radius no pivot can overshoot: the group whose variables moved, and in it the one that moved most (by
    the step, the others by the step / (size - 1)), are the pivot's choices; chi-square against uniform."""
    from scipy.stats import chisquare

    c = paper_constraints()
    rng = np.random.default_rng(0)
    groups, variables = [], [[] for _ in c.slices]
    for _ in range(4000):
        dx = generate_candidate(c, c.x0(), 1e6, rng, max_pivots=1) - c.x0()
        moved = [j for j, s in enumerate(c.slices) if np.abs(dx[s]).max() > 0]
        assert len(moved) == 1
        groups.append(moved[0])
        variables[moved[0]].append(int(np.argmax(np.abs(dx[c.slices[moved[0]]]))))
    assert chisquare(np.bincount(groups)).pvalue > 1e-3
    for j, chosen in enumerate(variables):
        assert chisquare(np.bincount(chosen, minlength=c.groups[j].size)).pvalue > 1e-3


def test_the_children_left_over_go_to_the_best_survivors():
    """Algorithm 1 line 12: `children` over the survivors, the first `children mod |P|` (the best ones) one
    more. Parents far apart and a small radius tell whose child each candidate is."""
    from optimizer.random_search import candidates_of_generation

    c = paper_constraints()
    config = RandomSearchConfig(generations=6, children=8, population=3)
    rng = np.random.default_rng(0)
    parents = [generate_candidate(c, c.x0(), c.r_max(), rng) for _ in range(3)]
    radius = config.radius(c.r_max(), 6)
    assert min(np.linalg.norm(a - b) for i, a in enumerate(parents) for b in parents[i + 1:]) > 2 * radius
    children = candidates_of_generation(c, config, 0, 6, parents, c.r_max())
    whose = [int(np.argmin([np.linalg.norm(x - p) for p in parents])) for x in children]
    assert np.bincount(whose, minlength=3).tolist() == [3, 3, 2]


@pytest.mark.parametrize("config", [SMALL, RandomSearchConfig(generations=3, children=10, population=3,
                                                              decay="algorithm", squared_radius=True,
                                                              evaluate_x0=False)])
@pytest.mark.parametrize("kind", SYNTHETIC_KINDS)
def test_every_candidate_of_every_generation_is_feasible(kind, config):
    c = paper_constraints()
    res = minimize(make_objective(kind), c, config, seed=2)
    assert res.evaluations == config.evaluations == len(res.history)
    assert {p.generation for p in res.history} == set(range(0 if config.evaluate_x0 else 1,
                                                              config.generations + 1))
    for p in res.history:
        assert _exactly_feasible(c, p.x)


def test_generation_radius_follows_the_chosen_decay():
    r = 2.0
    text, alg = RandomSearchConfig(decay="text"), RandomSearchConfig(decay="algorithm")
    assert text.radius(r, 1) == r and text.radius(r, 3) == pytest.approx(r * INV_PHI ** 2)
    assert alg.radius(r, 1) == pytest.approx(r * INV_PHI) and alg.radius(r, 3) == pytest.approx(r * INV_PHI ** 3)
    assert INV_PHI == pytest.approx((math.sqrt(5) - 1) / 2)


def test_remove_redundant_keeps_the_best_separated_points():
    rng = np.random.default_rng(5)
    c = paper_constraints()
    pts = sorted((Point(generate_candidate(c, c.x0(), c.r_max(), rng), float(v), 1, k)
                  for k, v in enumerate(rng.random(60))), key=lambda p: p.value)
    radius = 2.0
    kept = remove_redundant(pts, radius, population=50)
    assert kept[0] is pts[0]
    assert [p.value for p in kept] == sorted(p.value for p in kept)
    for a in range(len(kept)):
        for b in range(a):
            assert np.linalg.norm(kept[a].x - kept[b].x) >= radius
    for p in pts:  # every dropped point is near a better kept one
        if all(p is not q for q in kept):
            assert any(q.value <= p.value and np.linalg.norm(p.x - q.x) < radius for q in kept)
    assert len(remove_redundant(pts, 0.0, population=5)) == 5


def test_converges_to_the_optimum_of_the_shifted_quadratic():
    # Measured: 16 generations x 256 children with one survivor end within
    # 2e-3 .. 6e-3 mm of the optimum (5 seeds); 12 x 128 within 0.014-0.10 mm;
    # at the paper's 4 x 64 with 8 survivors the best is still 0.6-1.2 mm
    # away, because the radius shrinks by phi each generation whatever the
    # progress (the total travel left after generation g is r_g phi^2).
    c = paper_constraints()
    f = make_objective("quadratic")
    config = RandomSearchConfig(generations=12, children=128, population=1)
    for seed in range(1):
        res = minimize(f, c, config, seed=seed)
        assert np.linalg.norm(res.best_x - np.array(PAPER_OPTIMUM)) < 0.15
        assert res.best_value < 0.15 ** 2
        assert res.best_value == pytest.approx(f(res.best_x), abs=0)


def test_paper_budget_improves_on_x0_every_generation_or_keeps_the_best():
    c = paper_constraints()
    f = make_objective("quadratic")
    res = minimize(f, c, RandomSearchConfig(), seed=0)
    assert res.evaluations == 257 and res.failed == 0
    best = np.minimum.accumulate(res.best_by_generation)
    assert best[-1] < 0.25 * f(c.x0())
    assert res.best_value == best[-1] == res.best_so_far()[-1]


@pytest.mark.parametrize("kind", SYNTHETIC_KINDS)
def test_results_are_reproducible_by_seed(kind):
    c = paper_constraints()
    f = make_objective(kind)
    a, b, other = (minimize(f, c, SMALL, seed=s) for s in (7, 7, 8))
    assert [p.value for p in a.history] == [p.value for p in b.history]
    assert all(np.array_equal(p.x, q.x) for p, q in zip(a.history, b.history))
    assert np.array_equal(a.best_x, b.best_x) and a.best_value == b.best_value
    assert [p.value for p in a.history[1:]] != [p.value for p in other.history[1:]]


class _Faulty:
    """Quadratic that raises, returns NaN or hangs in parts of the design space."""

    def __init__(self, hang=0.0):
        self.f = make_objective("quadratic")
        self.hang = hang

    def __call__(self, x):
        if x[0] > 6.5:
            raise RuntimeError("mesh inverted")
        if x[3] > 6.5:
            return float("nan")
        if self.hang and x[5] > 5.0:
            time.sleep(self.hang)
        return self.f(x)


def test_failing_evaluations_are_recorded_rank_last_and_the_run_goes_on():
    c = paper_constraints()
    res = minimize(_Faulty(), c, SMALL, seed=1)
    reasons = [f["reason"] for f in res.failures]
    assert res.failed == len(reasons) > 0
    assert any("RuntimeError: mesh inverted" in r for r in reasons)
    assert any("nan" in r for r in reasons)
    assert res.evaluations == SMALL.evaluations
    assert math.isfinite(res.best_value)
    failed = [p for p in res.history if not p.ok]
    assert all(p.value == math.inf for p in failed)
    assert res.best_x[0] <= 6.5 and res.best_x[3] <= 6.5
    assert len({p.generation for p in res.history}) == SMALL.generations + 1
    failed_keys = {(p.generation, p.index) for p in failed}
    assert len(res.survivors) == SMALL.generations
    assert all(s and not (set(s) & failed_keys) for s in res.survivors)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_timed_out_evaluation_is_recorded_and_ranks_last(workers):
    c = paper_constraints()
    config = RandomSearchConfig(generations=1, children=12, population=2)
    hang = _Faulty(hang=1.0)
    executor = make_executor(workers)
    try:
        res = minimize(hang, c, config, seed=0, timeout=0.1, executor=executor)
    finally:
        executor.close()
    timeouts = [f for f in res.failures if f["status"] == "timeout"]
    slow = [p for p in res.history if p.x[5] > 5.0 and p.x[0] <= 6.5 and p.x[3] <= 6.5]
    assert len(slow) > 0 and len(timeouts) == len(slow)
    assert all("no result after 0.1 s" in f["reason"] for f in timeouts)
    assert all(p.value == math.inf for p in slow)
    assert math.isfinite(res.best_value)


@pytest.mark.parametrize("field, value", [("generations", 0), ("children", 0), ("population", 0),
                                          ("max_pivots", -3), ("generations", 2.5), ("generations", True),
                                          ("children", 4.0)])
def test_bad_config_names_the_input_value_and_range(field, value):
    with pytest.raises(ValueError, match=rf"{field} = {value!r} is outside the valid range: integers in \[1, inf\)"):
        RandomSearchConfig(**{field: value})


def test_unknown_decay_and_objective_are_rejected():
    with pytest.raises(ValueError, match=r"decay = 'linear' is not one of \('text', 'algorithm'\)"):
        RandomSearchConfig(decay="linear")
    with pytest.raises(ValueError, match=r"objective = 'sphere' is not one of \('quadratic'"):
        make_objective("sphere")
    with pytest.raises(ValueError, match="position = 'middle' is not one of"):
        make_objective("quadratic", position="middle")


def test_numpy_integers_in_the_config_become_ints_and_a_logged_run_writes_them(tmp_path):
    config = RandomSearchConfig(generations=np.int64(1), children=np.int64(4), population=np.int32(2))
    assert [type(v) for v in (config.generations, config.children, config.population)] == [int, int, int]
    c = paper_constraints()
    log = tmp_path / "evaluations.jsonl"
    res = minimize(make_objective("quadratic"), c, config, seed=0, log_path=log)
    header = json.loads(log.read_text().splitlines()[0])
    assert header["config"]["children"] == 4 and res.evaluations == 5 == len(log.read_text().splitlines()) - 1


@pytest.mark.parametrize("timeout", [0, -1.0, math.inf, math.nan, True, "1"])
def test_a_timeout_outside_the_positive_finite_seconds_is_refused(timeout):
    with pytest.raises(ValueError, match=rf"timeout = {re.escape(repr(timeout))} is outside the valid range: "
                                         r"None or seconds in \(0, inf\)"):
        minimize(make_objective("quadratic"), paper_constraints(), SMALL, timeout=timeout)


def test_a_run_where_every_evaluation_fails_has_no_survivors():
    c = paper_constraints()
    config = RandomSearchConfig(generations=2, children=4, population=2)
    res = minimize(lambda x: float("nan"), c, config)
    assert res.failed == res.evaluations == 9 and res.best_value == math.inf and res.best_x is None
    assert res.nothing_succeeded().startswith("no evaluation succeeded: all 9 failed (the first: ")
    assert res.survivors == [[], []]  # not the failed X0
    # the failed X0 is still the parent: generation 2 searches around it, within its radius
    second = [p for p in res.history if p.generation == 2]
    assert all(np.linalg.norm(p.x - c.x0()) <= config.radius(c.r_max(), 2) for p in second)


def _points_of(res):
    """The survivors after each generation as Points, best first (the order Algorithm 3 keeps them in)."""
    by_key = {(p.generation, p.index): p for p in res.history}
    return [[by_key[key] for key in keys] for keys in res.survivors]


# Algorithm 3 with r_next = r_max phi^-g: the survivors after generation g are pairwise at least
# r_max phi^-g apart, whichever decay the candidates use (Algorithm 3 uses phi^-g in both readings; r_max is
# the distance, or with squared_radius the squared distance). Measured (seed 0, 6-8 survivors): the closest pair
# sits at 1.003-3.0 r_max phi^-g, mostly below 1.1, so the thinning binds; with radius 0 survivors are closer.
@pytest.mark.parametrize("config", [RandomSearchConfig(), RandomSearchConfig(decay="algorithm"),
                                    RandomSearchConfig(generations=3, children=32, population=6,
                                                       squared_radius=True, evaluate_x0=False)])
@pytest.mark.parametrize("kind", SYNTHETIC_KINDS)
def test_survivors_of_generation_g_are_at_least_r_max_phi_to_the_minus_g_apart(kind, config):
    c = paper_constraints()
    res = minimize(make_objective(kind), c, config, seed=0)
    r_max = c.r_max(squared=config.squared_radius)
    survivors = _points_of(res)
    assert len(survivors) == config.generations
    for g, kept in enumerate(survivors, start=1):
        assert 1 <= len(kept) <= config.population
        for a in range(len(kept)):
            for b in range(a):
                assert np.linalg.norm(kept[a].x - kept[b].x) >= r_max * INV_PHI ** g, (g, a, b)
    # With squared_radius, r_max^2 phi^-g = 58.5 phi^-g "mm" is near the feasible set's diameter (at most
    # 2 r_max = 15.3 mm): measured, one survivor per generation.
    if not config.squared_radius:
        assert max(len(kept) for kept in survivors) > 1


# Algorithm 1 lines 23-25: the survivors after generation g are Algorithm 3 applied to A = P u C (the previous
# survivors and generation g's successful children) sorted by value: every point of A left out lies closer than
# r_max phi^-g to a survivor at least as good, or ranks no better than the last of N_pop survivors.
@pytest.mark.parametrize("config", [RandomSearchConfig(), RandomSearchConfig(generations=6, children=32,
                                                                             population=3)])
@pytest.mark.parametrize("kind", SYNTHETIC_KINDS)
def test_every_point_of_survivors_and_children_left_out_is_redundant_or_beyond_n_pop(kind, config):
    c = paper_constraints()
    res = minimize(make_objective(kind), c, config, seed=1)
    r_max = c.r_max()
    previous = [p for p in res.history if p.generation == 0 and p.ok]
    for g, kept in enumerate(_points_of(res), start=1):
        pool = previous + [p for p in res.history if p.generation == g and p.ok]
        assert [p.value for p in kept] == sorted(p.value for p in kept)
        assert kept[0].value == min(p.value for p in pool)
        for p in pool:
            if any(p is q for q in kept):
                continue
            redundant = any(q.value <= p.value and np.linalg.norm(p.x - q.x) < r_max * INV_PHI ** g for q in kept)
            beyond = len(kept) == config.population and p.value >= kept[-1].value
            assert redundant or beyond, (g, p.generation, p.index)
        previous = kept


# Elitism (Algorithm 1 line 23 ranks P u C, and Algorithm 3 keeps the first of the ranking): the best point
# found so far always survives, so the best survivor's value never rises, and after a generation with no child
# better than the previous best, the best survivor is an older point. The runs are chosen to contain such a
# generation (measured: generations 2 and 3 of the quadratic's seed 0; 3, 4 and 6 of rastrigin's, population 1).
@pytest.mark.parametrize("kind, config", [("quadratic", RandomSearchConfig()),
                                          ("rastrigin", RandomSearchConfig(generations=6, children=32,
                                                                           population=1))])
def test_the_best_point_so_far_survives_every_generation(kind, config):
    c = paper_constraints()
    res = minimize(make_objective(kind), c, config, seed=0)
    best = [kept[0] for kept in _points_of(res)]
    for g, b in enumerate(best, start=1):
        assert b.value == min(p.value for p in res.history if p.generation <= g and p.ok)
    assert all(later.value <= earlier.value for earlier, later in zip(best, best[1:]))
    stalled = [g for g in range(2, config.generations + 1) if res.best_by_generation[g] >= best[g - 2].value]
    assert stalled, "the run must have a generation with no better child; choose another seed"
    for g in stalled:
        assert best[g - 1] is best[g - 2] and best[g - 1].generation < g


class _WorseInGeneration:
    """The quadratic, except that every candidate of one generation scores `worse` (counts the calls: the
    serial executor evaluates X0 first, then each generation's candidates in order)."""

    def __init__(self, generation, config, worse=1e6):
        self.f, self.worse, self.calls = make_objective("quadratic"), worse, 0
        start = int(config.evaluate_x0) + (generation - 1) * config.children
        self.calls_of_generation = range(start, start + config.children)

    def __call__(self, x):
        call, self.calls = self.calls, self.calls + 1
        return self.worse if call in self.calls_of_generation else self.f(x)


# Elitism, constructed: generation 2 has no child better than generation 1's survivors, so all of those
# survive generation 2 (in order, ahead of any child: they rank first and are already r_max phi^-1 >= r_max
# phi^-2 apart) and generation 3 searches around them, not around generation 2's children.
@pytest.mark.parametrize("population", [1, 4])
def test_a_generation_with_no_better_child_keeps_the_previous_survivors(population):
    c = paper_constraints()
    config = RandomSearchConfig(generations=3, children=16, population=population)
    res = minimize(_WorseInGeneration(2, config), c, config, seed=0)
    assert [p.value == 1e6 for p in res.history] == [p.generation == 2 for p in res.history]
    first, second, _ = res.survivors
    assert res.best_by_generation[2] == 1e6 > res.best_by_generation[1]
    assert second[:len(first)] == first
    parents = _points_of(res)[1]
    assert parents[0].value == min(p.value for p in res.history if p.generation <= 1)
    assert all(any(np.linalg.norm(p.x - q.x) <= config.radius(c.r_max(), 3) for q in parents)
               for p in res.history if p.generation == 3)
