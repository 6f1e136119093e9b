"""Executors give the same run; the log makes a run resumable and checks what it resumes."""

import json
import os

import numpy as np
import pytest

from optimizer.constraints import paper_constraints
from optimizer.evaluation import DaskExecutor, ExecutorError, ProcessExecutor, SerialExecutor, evaluate_one
from optimizer.objectives import make_objective
from optimizer.random_search import RandomSearchConfig, minimize

CONFIG = RandomSearchConfig(generations=3, children=12, population=3)
C = paper_constraints()


def _run(executor, objective=None, **kw):
    return minimize(objective or make_objective("rastrigin"), C, CONFIG, seed=4, executor=executor, **kw)


def _same(a, b):
    assert [p.value for p in a.history] == [p.value for p in b.history]
    assert all(np.array_equal(p.x, q.x) for p, q in zip(a.history, b.history))
    assert np.array_equal(a.best_x, b.best_x) and a.best_value == b.best_value
    assert a.best_by_generation == b.best_by_generation


@pytest.fixture(scope="module")
def serial_run():
    return _run(SerialExecutor())


def test_process_pool_matches_serial(serial_run):
    pool = ProcessExecutor(2)
    try:
        _same(_run(pool), serial_run)
    finally:
        pool.close()


def test_dask_local_cluster_matches_the_process_pool(serial_run):
    """On worker processes, so that the objective is serialised as it is to a remote cluster (in-process
    workers share it): to the last bit, which an unaligned copy of its arrays had cost."""
    from dask import distributed  # a dependency of the package: no skip
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, distributed.Client(cluster) as client:
        dask_run = _run(DaskExecutor(client))
    pool = ProcessExecutor(2)
    try:
        pool_run = _run(pool)
    finally:
        pool.close()
    _same(dask_run, pool_run)
    _same(dask_run, serial_run)


def test_every_evaluation_is_logged_once_with_its_candidate(tmp_path, serial_run):
    log = tmp_path / "log.jsonl"
    res = _run(SerialExecutor(), log_path=log)
    lines = [json.loads(s) for s in log.read_text().splitlines()]
    assert lines[0]["type"] == "header" and lines[0]["seed"] == 4
    evals = lines[1:]
    keys = [(r["generation"], r["index"]) for r in evals]
    assert len(keys) == len(set(keys)) == res.evaluations
    by_key = {(p.generation, p.index): p for p in res.history}
    for r in evals:
        p = by_key[(r["generation"], r["index"])]
        assert np.array_equal(np.array(r["x"]), p.x) and r["value"] == p.value and r["status"] == "ok"


@pytest.mark.parametrize("keep", [0, 1, 7, 14, 30])
def test_resume_from_a_cut_log_evaluates_only_the_rest(tmp_path, serial_run, keep):
    log = tmp_path / "log.jsonl"
    _run(SerialExecutor(), log_path=log)
    lines = log.read_text().splitlines(keepends=True)
    # header + `keep` evaluations + half of the next line (a writer killed mid-line)
    log.write_text("".join(lines[: 1 + keep]) + lines[1 + keep][: len(lines[1 + keep]) // 2])
    res = _run(SerialExecutor(), log_path=log, resume=True)
    _same(res, serial_run)
    assert res.evaluated == serial_run.evaluations - keep
    records = [json.loads(s) for s in log.read_text().splitlines()][1:]
    keys = [(r["generation"], r["index"]) for r in records]
    assert len(keys) == len(set(keys)) == serial_run.evaluations


def test_resuming_a_complete_log_evaluates_nothing(tmp_path, serial_run):
    log = tmp_path / "log.jsonl"
    _run(SerialExecutor(), log_path=log)

    def refuse(x):
        raise AssertionError("a logged evaluation was evaluated again")

    res = minimize(refuse, C, CONFIG, seed=4, log_path=log, resume=True)
    assert res.evaluated == 0
    assert res.best_value == serial_run.best_value and np.array_equal(res.best_x, serial_run.best_x)


def test_a_log_of_another_seed_or_config_is_refused(tmp_path):
    log = tmp_path / "log.jsonl"
    _run(SerialExecutor(), log_path=log)
    f = make_objective("rastrigin")
    with pytest.raises(ValueError, match=r"belongs to another run \(seed: log has 4, this run has 5\)"):
        minimize(f, C, CONFIG, seed=5, log_path=log, resume=True)
    with pytest.raises(ValueError, match=r"belongs to another run \(config: "):
        minimize(f, C, RandomSearchConfig(generations=3, children=13, population=3), seed=4,
                 log_path=log, resume=True)
    with pytest.raises(ValueError, match="already holds"):
        minimize(f, C, CONFIG, seed=4, log_path=log)


def test_a_resume_without_a_log_is_refused_and_one_of_a_torn_header_starts_afresh(tmp_path, serial_run):
    log = tmp_path / "log.jsonl"
    with pytest.raises(ValueError, match="does not exist: nothing to resume"):
        _run(SerialExecutor(), log_path=log, resume=True)
    assert not log.exists()
    log.write_text('{"type": "hea')  # killed while writing the header
    _same(_run(SerialExecutor(), log_path=log, resume=True), serial_run)


def test_one_log_has_one_writer_at_a_time(tmp_path, serial_run):
    # Two runs resuming one log at once had logged its evaluations twice, and no resume read it after that.
    from optimizer.evaluation import RunLog

    log = tmp_path / "log.jsonl"
    _run(SerialExecutor(), log_path=log)
    holder = RunLog(log, {})
    holder._lock()  # another run, still writing
    with pytest.raises(ValueError, match="is being written by another run"):
        _run(SerialExecutor(), log_path=log, resume=True)
    holder.close()
    _same(_run(SerialExecutor(), log_path=log, resume=True), serial_run)  # the lock goes with its run


@pytest.mark.parametrize("line, words", [("{not json\n", "is not a JSON record"),
                                         ('{"type": "eval"}\n', "is not an evaluation record")])
def test_a_log_line_that_no_run_wrote_is_named_by_its_number(tmp_path, line, words):
    log = tmp_path / "log.jsonl"
    _run(SerialExecutor(), log_path=log)
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:3] + [line] + lines[3:]))
    with pytest.raises(ValueError, match=f"log.jsonl:4 {words}"):
        _run(SerialExecutor(), log_path=log, resume=True)


@pytest.mark.parametrize("edit, words", [
    (lambda r: r.pop("value"), "value = None is invalid for status 'ok'; valid: a finite number"),
    (lambda r: r.update(value=None), "value = None is invalid for status 'ok'"),
    (lambda r: r.update(status="weird"), "status = 'weird' is invalid; valid: ok, failed, timeout"),
    (lambda r: r.update(generation="1"), "generation = '1' is invalid; valid: an integer >= 0"),
    (lambda r: r.update(index=-1), "index = -1 is invalid"),
    (lambda r: r.update(x="5,5,5"), "x = '5,5,5' is invalid; valid: a list of numbers"),
])
def test_a_damaged_record_is_named_by_its_line_and_field(tmp_path, edit, words):
    log = tmp_path / "log.jsonl"
    _run(SerialExecutor(), log_path=log)
    lines = log.read_text().splitlines()
    rec = json.loads(lines[3])
    assert rec["status"] == "ok"
    edit(rec)
    lines[3] = json.dumps(rec)
    log.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=f"log.jsonl:4: {words}".replace("(", r"\(").replace(")", r"\)")):
        _run(SerialExecutor(), log_path=log, resume=True)


def test_a_log_that_holds_one_evaluation_twice_is_refused(tmp_path):
    log = tmp_path / "log.jsonl"
    _run(SerialExecutor(), log_path=log)
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines[:4] + [lines[3]] + lines[4:]) + "\n")
    rec = json.loads(lines[3])
    with pytest.raises(ValueError, match=rf"holds evaluation \({rec['generation']}, {rec['index']}\) twice"):
        _run(SerialExecutor(), log_path=log, resume=True)


def test_a_logged_candidate_that_differs_from_the_regenerated_one_is_refused(tmp_path):
    log = tmp_path / "log.jsonl"
    _run(SerialExecutor(), log_path=log)
    lines = log.read_text().splitlines()
    rec = json.loads(lines[5])
    rec["x"][0] += 1e-12
    lines[5] = json.dumps(rec)
    log.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=rf"evaluation \({rec['generation']}, {rec['index']}\) has x = "):
        _run(SerialExecutor(), log_path=log, resume=True)


def test_failures_come_back_from_the_log_as_failures(tmp_path):
    def flaky(x):
        if x[1] > 5.3:
            raise RuntimeError("no convergence")
        return float(np.sum((x - 5.0) ** 2))

    log = tmp_path / "log.jsonl"
    first = minimize(flaky, C, CONFIG, seed=1, log_path=log)
    again = minimize(flaky, C, CONFIG, seed=1, log_path=log, resume=True)
    assert first.failed > 0 and again.failed == first.failed and again.evaluated == 0
    assert again.failures == first.failures
    failed_records = [json.loads(s) for s in log.read_text().splitlines()[1:]]
    failed_records = [r for r in failed_records if r["status"] != "ok"]
    assert len(failed_records) == first.failed
    assert all(r["value"] is None and "RuntimeError: no convergence" in r["reason"] for r in failed_records)


class _KillsItsWorkerOnce:
    """Rastrigin, but the first call with x[0] > 5 of all processes kills the process it runs in."""

    def __init__(self, flag):
        self.flag, self.f = str(flag), make_objective("rastrigin")

    def __call__(self, x):
        if x[0] > 5.0:
            try:
                os.close(os.open(self.flag, os.O_CREAT | os.O_EXCL))
            except FileExistsError:
                return self.f(x)
            os._exit(9)
        return self.f(x)


def test_a_worker_that_dies_once_takes_nothing_down_with_it(tmp_path, serial_run):
    # A dead worker breaks the pool and every evaluation pending in it: none of that is the candidates'
    # failure, so each is evaluated again alone, and the run is the serial run, every record "ok".
    log = tmp_path / "log.jsonl"
    pool = ProcessExecutor(2)
    try:
        res = _run(pool, log_path=log, objective=_KillsItsWorkerOnce(tmp_path / "died"))
    finally:
        pool.close()
    assert (tmp_path / "died").exists()
    _same(res, serial_run)
    records = [json.loads(s) for s in log.read_text().splitlines()[1:]]
    assert len(records) == serial_run.evaluations and all(r["status"] == "ok" for r in records)


def _kills_its_worker_above(x):
    """Rastrigin, but a design with x[0] > 5.3 kills the process it is evaluated in, every time (a native
    crash of the solver on that geometry)."""
    if x[0] > 5.3:
        os._exit(11)
    return make_objective("rastrigin")(x)


def test_a_design_that_kills_its_worker_is_its_failure_and_the_run_goes_on(tmp_path, serial_run):
    log = tmp_path / "log.jsonl"
    pool = ProcessExecutor(2)
    try:
        res = _run(pool, log_path=log, objective=_kills_its_worker_above)
    finally:
        pool.close()
    crashed = {(f["generation"], f["index"]) for f in res.failures if f["status"] == "crashed"}
    above = {(p.generation, p.index) for p in res.history if p.x[0] > 5.3}
    assert crashed == above and len(above) >= 2 and res.failed == len(above)
    assert all(p.value == make_objective("rastrigin")(p.x) for p in res.history if p.x[0] <= 5.3)
    records = [json.loads(s) for s in log.read_text().splitlines()[1:]]
    assert len(records) == res.evaluations and {r["status"] for r in records} == {"ok", "crashed"}
    resumed = _run(SerialExecutor(), log_path=log, resume=True, objective=_kills_its_worker_above)
    assert resumed.evaluated == 0 and resumed.failed == res.failed  # read back from the log, not run again


class _KillsItsWorkerAt:
    """Rastrigin, but the design `at` kills the process it is evaluated in, every time."""

    def __init__(self, at):
        self.at, self.f = np.asarray(at), make_objective("rastrigin")

    def __call__(self, x):
        if np.array_equal(x, self.at):
            os._exit(11)
        return self.f(x)


@pytest.mark.parametrize("crashes", [True, False])
def test_on_dask_a_design_that_kills_its_workers_is_its_failure_and_one_that_killed_one_is_not(
        tmp_path, serial_run, crashes):
    # Dask gives up on every task a dying worker held (KilledWorker; with allowed-failures 0, at the first
    # death), the culprit's neighbour too: each is run again alone, and only the culprit crashes. One
    # culprit, one death or two: a nanny can miss the restart of a worker that dies as it starts, and a
    # design that kills worker after worker can leave a local cluster with none (README, optimize).
    import dask
    from dask import distributed

    culprit = serial_run.history[len(serial_run.history) // 2]
    f = _KillsItsWorkerAt(culprit.x) if crashes else _KillsItsWorkerOnce(tmp_path / "died")
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=":0") as cluster, distributed.Client(cluster) as client:
        res = _run(DaskExecutor(client), objective=f)
    if not crashes:
        assert (tmp_path / "died").exists()
        _same(res, serial_run)
        return
    crashed = [(f["generation"], f["index"]) for f in res.failures if f["status"] == "crashed"]
    assert crashed == [(culprit.generation, culprit.index)] and res.failed == 1
    others = [p for p in res.history if (p.generation, p.index) != crashed[0]]
    assert len(others) == len(res.history) - 1
    assert all(p.value == make_objective("rastrigin")(p.x) for p in others)


def test_an_objective_that_does_not_pickle_is_refused_before_any_evaluation(tmp_path):
    log = tmp_path / "log.jsonl"
    pool = ProcessExecutor(2)
    try:
        with pytest.raises(ExecutorError, match="does not pickle"):
            _run(pool, log_path=log, objective=lambda x: float(np.sum(x)))
    finally:
        pool.close()
    assert len(log.read_text().splitlines()) == 1  # the header only


def test_evaluate_one_turns_bad_outputs_into_failures():
    x = np.full(8, 5.0)
    assert evaluate_one(lambda x: {"objective": 2.0, "status": "ok"}, x).value == 2.0
    bad = evaluate_one(lambda x: {"objective": 2.0, "status": "diverged"}, x)
    assert bad.status == "failed" and "diverged" in bad.reason and bad.value == float("inf")
    assert "not a number" in evaluate_one(lambda x: "x", x).reason
    assert "inf" in evaluate_one(lambda x: float("inf"), x).reason
