"""Contracts with the rest of the project: import hygiene and the docking plug-in."""

import json
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from optimizer.objectives import DOCKING_MISSING, make_objective
from puzzlebot.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_optimizer_imports_no_simulator_and_no_dask():
    code = ("import sys, optimizer, optimizer.baselines, optimizer.random_search, optimizer.evaluation; "
            "print([m for m in ('sim_env', 'mujoco', 'gymnasium', 'dask', 'distributed', 'matplotlib', "
            "'models.docking') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_docking_objective_reports_a_missing_model(monkeypatch):
    monkeypatch.setitem(sys.modules, "models.docking", None)  # import of models.docking fails
    with pytest.raises(ValueError, match=DOCKING_MISSING):
        make_objective("docking", position="upper")


def _fake_evaluate(x, position):
    # The agreed signature: models.docking.evaluate(x, position) -> dict.
    if x[0] > 7.0:
        return {"objective": float("nan"), "status": "solver diverged"}
    shift = 0.5 if position == "upper" else 1.0
    return {"objective": float(np.sum((x - 5.0 - shift * np.array([1, -1, 0, 1, -1, 0, 0, 0])) ** 2)),
            "status": "ok"}


def test_a_models_docking_with_evaluate_plugs_in_without_changes(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("models.docking")
    fake.evaluate = _fake_evaluate
    _fake_evaluate.__module__ = "models.docking"
    monkeypatch.setitem(sys.modules, "models.docking", fake)
    f = make_objective("docking", position="lower")
    assert f(np.full(8, 5.0)) == _fake_evaluate(np.full(8, 5.0), "lower")
    argv = ["optimize", "--objective", "docking", "--position", "upper", "--generations", "2",
            "--children", "16", "--seed", "0", "--workers", "1", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["evaluations"] == 33
    assert out["best_by_generation"][0] == pytest.approx(1.0)  # X0 with position "upper" (4.0 for "lower")
    assert out["best_value"] <= out["best_by_generation"][0]
    assert all("solver diverged" in f["reason"] for f in out["failures"])


def test_bench_runs_a_docking_model_when_there_is_one(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("models.docking")
    fake.evaluate = _fake_evaluate
    monkeypatch.setitem(sys.modules, "models.docking", fake)
    argv = ["bench", "optimizer", "--objectives", "docking", "--docking-seeds", "2", "--repeats", "1",
            "--skip-executor-timings",
            "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["docking_seeds"] == 2 and out["notes"] == []
    assert set(out["methods"]["random_search"]["per_objective"]) == {"docking"}
    assert out["executors"]["docking_paper_run_seconds"] > 0


def test_synthetic_optimum_moves_inside_other_bounds():
    from optimizer.constraints import paper_constraints

    c = paper_constraints(h_upper=6.0, w_upper=7.0)
    f = make_objective("quadratic", constraints=c)
    x_opt = np.array(f.x_opt)
    assert c.contains(x_opt) and f(x_opt) == 0.0
    assert np.all(x_opt > c.lower) and np.all(x_opt < c.upper)
    assert f(c.x0()) > 0.0
