"""`puzzlebot optimize`: the contract, bad input, SIGKILL and resume, the Dask path."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from optimizer.objectives import docking_available
from puzzlebot.cli import main

ROOT = Path(__file__).resolve().parents[2]
RUN = ["--objective", "quadratic", "--position", "upper", "--generations", "3", "--children", "8",
       "--population", "2", "--seed", "3", "--json"]


def _cli(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "puzzlebot", "optimize", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def _evals(log):
    return [json.loads(s) for s in Path(log).read_text().splitlines()[1:]]


def test_optimize_prints_the_contract_and_writes_its_files(tmp_path):
    proc = _cli(*RUN, "--out", str(tmp_path), "--workers", "2")
    out = json.loads(proc.stdout)
    for key in ("best_x", "best_value", "evaluations", "failed", "seconds", "best_by_generation"):
        assert key in out
    assert out["evaluations"] == 1 + 3 * 8 and out["failed"] == 0 and len(out["best_x"]) == 8
    assert len(out["best_by_generation"]) == 4 and min(out["best_by_generation"]) == out["best_value"]
    assert (tmp_path / "convergence.png").stat().st_size > 1000
    assert len(_evals(tmp_path / "evaluations.jsonl")) == out["evaluations"]
    assert "optimize" in proc.stderr  # the progress bar
    # result.json says which libraries made it, as the interpreter that ran it reports them
    import scipy

    assert json.loads((tmp_path / "result.json").read_text())["software"]["packages"]["scipy"] == scipy.__version__


def test_resume_after_sigkill_mid_generation_gives_the_same_run(tmp_path):
    slow = [*RUN, "--sleep", "0.2", "--workers", "2"]
    ref = json.loads(_cli(*slow, "--out", str(tmp_path / "ref")).stdout)
    total = ref["evaluations"]

    out = tmp_path / "killed"
    log = out / "evaluations.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "puzzlebot", "optimize", *slow, "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        # X0 and generation 1 are 9 evaluations: kill after 3 of generation 2.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if log.exists() and len(log.read_text().splitlines()) >= 1 + 12:
                break
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGKILL)  # the run and its pool workers, mid-generation
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    before = _evals(log)
    per_gen = np.bincount([r["generation"] for r in before], minlength=4)
    assert 0 < len(before) < total
    assert any(0 < n < 8 for n in per_gen[1:]), per_gen  # a generation was cut

    resumed = json.loads(_cli(*slow, "--out", str(out), "--resume").stdout)
    assert resumed["best_x"] == ref["best_x"] and resumed["best_value"] == ref["best_value"]
    assert resumed["best_by_generation"] == ref["best_by_generation"]
    assert resumed["evaluations"] == total and resumed["evaluated"] == total - len(before)
    after = _evals(log)
    keys = [(r["generation"], r["index"]) for r in after]
    assert len(keys) == len(set(keys)) == total  # nothing evaluated twice
    assert after[: len(before)] == before


def test_a_main_process_killed_alone_leaves_no_worker_holding_the_log(tmp_path):
    """`kill -9` of the optimiser alone (the OOM killer does that), not of its process group: its pool workers
    must not keep the run log's lock, or the resume is refused as another run's (forked workers had held it)."""
    slow = [*RUN, "--sleep", "0.2", "--workers", "2"]
    out = tmp_path / "killed"
    log = out / "evaluations.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "puzzlebot", "optimize", *slow, "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (log.exists() and len(log.read_text().splitlines()) >= 1 + 6):
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)  # the main process only
        proc.wait(timeout=30)
        resumed = _cli(*slow, "--out", str(out), "--resume", check=False)
        assert resumed.returncode == 0, resumed.stderr
        assert json.loads(resumed.stdout)["evaluations"] == 1 + 3 * 8
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # whatever is left of the killed run's session
        except ProcessLookupError:
            pass


def test_the_scheduler_option_runs_on_a_dask_cluster_with_the_same_result(tmp_path, capsys):
    from dask import distributed  # a dependency of the package: no skip
    assert main(["optimize", *RUN, "--out", str(tmp_path / "pool"), "--workers", "2"]) == 0
    pool = json.loads(capsys.readouterr().out)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster:
        assert main(["optimize", *RUN, "--out", str(tmp_path / "dask"),
                     "--scheduler", cluster.scheduler_address]) == 0
    dask = json.loads(capsys.readouterr().out)
    assert dask["executor"].startswith("dask")
    assert dask["best_x"] == pool["best_x"] and dask["best_value"] == pool["best_value"]
    assert dask["best_by_generation"] == pool["best_by_generation"]


@pytest.mark.parametrize("args, words", [
    (["--generations", "0"], ["generations = 0", "[1, inf)"]),
    (["--children", "0"], ["children = 0", "[1, inf)"]),
    (["--workers", "0"], ["workers = 0", "[1, inf)"]),
    (["--seed", "-1"], ["seed = -1"]),
    (["--objective", "sphere"], ["objective = 'sphere'", "'quadratic', 'rastrigin', 'rosenbrock', 'docking'"]),
    (["--position", "side"], ["position = 'side'", "('upper', 'lower')"]),
    (["--timeout", "0"], ["timeout = 0.0", "(0, inf)"]),
    # inf and NaN are refused before the run, naming the option (they failed writing the log's header)
    (["--timeout", "inf"], ["--timeout = inf", "a finite number"]),
    (["--h-upper", "inf"], ["--h-upper = inf", "a finite number"]),
    (["--w-lower", "nan"], ["--w-lower = nan", "a finite number"]),
    (["--sleep", "inf"], ["--sleep = inf", "a finite number"]),
    (["--wire-offsets", "nan,0:0,0"], ["--wire-offsets = 'nan,0:0,0'", "finite offsets"]),
    (["--check-half-mesh"], ["--check-half-mesh", "objective = 'quadratic' has no mesh", "'docking'"]),
    (["--check-wire-spread"], ["--check-wire-spread", "objective = 'quadratic' has no wires", "'docking'"]),
    (["--h-lower", "5.5"], ["'h'", "lower = 5.5", "[0, 5.0]", "infeasible bounds"]),
    (["--w-lower", "3.0", "--w-upper", "4.5"], ["'w'", "upper = 4.5", "[5.0, inf)", "infeasible bounds"]),
])
def test_bad_input_is_one_clear_error_line(tmp_path, capsys, args, words):
    out = tmp_path / "run"
    argv = ["optimize", "--objective", "quadratic", "--out", str(out), "--workers", "1", *args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "puzzlebot optimize: error:" in err and "Traceback" not in err
    for word in words:
        assert word in err
    assert not out.exists() and "optimize: " not in err.replace("puzzlebot optimize: error", "")  # nor the bar


def test_bounds_wider_than_the_docking_lattice_takes_are_refused_with_the_docking_objective(tmp_path, capsys):
    # The model checks each design against its own lattice's bounds: wider ones would fail every design outside.
    argv = ["optimize", "--objective", "docking", "--out", str(tmp_path), "--workers", "1", "--h-lower", "3"]
    assert main(argv) == 2
    assert "--h-lower = 3: the docking model's lattice takes row heights in [3.5, 8] mm" in capsys.readouterr().err


def test_workers_that_fail_end_the_run_with_exit_1_and_the_reason(tmp_path, capsys, monkeypatch):
    import optimizer.random_search
    from optimizer.evaluation import ExecutorError

    def broken(*args, **kwargs):
        raise ExecutorError("candidate 3 of this generation could not be evaluated: BrokenProcessPool: ...")

    monkeypatch.setattr(optimizer.random_search, "minimize", broken)
    argv = ["optimize", "--objective", "quadratic", "--out", str(tmp_path), "--workers", "1", "--json"]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert [line for line in captured.err.splitlines() if line.startswith("ERROR")] == [
        "ERROR puzzlebot: candidate 3 of this generation could not be evaluated: BrokenProcessPool: ..."]
    assert json.loads(captured.out)["error"].startswith("candidate 3")


def test_a_run_where_every_evaluation_fails_exits_1_with_the_reason_and_no_best(tmp_path, capsys):
    argv = ["optimize", "--objective", "quadratic", "--generations", "2", "--children", "4", "--population", "2",
            "--workers", "1", "--sleep", "0.3", "--timeout", "0.05", "--out", str(tmp_path), "--json"]
    assert main(argv) == 1
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if line.startswith("ERROR")]
    assert errors == ["ERROR puzzlebot: no evaluation succeeded: all 9 failed (the first: no result after 0.05 s); "
                      "best_x is null"]
    out = json.loads(captured.out)
    assert out == json.loads((tmp_path / "result.json").read_text())
    assert out["best_x"] is None and out["best_value"] is None and out["failed"] == out["evaluations"] == 9


def test_docking_without_the_model_says_so(tmp_path, capsys, monkeypatch):
    # A None entry in sys.modules makes the import fail, as on an install without the docking model.
    monkeypatch.setitem(sys.modules, "models.docking", None)
    assert not docking_available()
    assert main(["optimize", "--objective", "docking", "--position", "upper", "--out", str(tmp_path)]) == 2
    assert "the docking objective needs models.docking, which is not available yet" in capsys.readouterr().err
