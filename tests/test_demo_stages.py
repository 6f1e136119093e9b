"""The demo's docking and optimisation stages: a stage whose solves fail has failed, and a rerun starts afresh.

The stages run in this process at their --quick size, with `fem.solve` replaced: given a time budget too
short for one Newton iteration (a real solve that fails, as a stuck one would), or, where the stage's
bookkeeping and not the physics is under test, returning the undeformed state as converged.
"""

import argparse
import dataclasses
import json

import numpy as np
import pytest

import fem
import optimizer
from puzzlebot.commands import demo

QUICK = argparse.Namespace(quick=True)


@pytest.fixture
def failing_solves(monkeypatch):
    """Every FEM solve stops on its time budget before its first load step converges."""
    solve = fem.solve

    def budgeted(model, loads, potentials=(), options=fem.SolverOptions(), initial=None):
        return solve(model, loads, potentials, dataclasses.replace(options, max_seconds=1e-4), initial)

    monkeypatch.setattr(fem, "solve", budgeted)


@pytest.fixture
def resting_solves(monkeypatch):
    """Every FEM solve converges at once, to the undeformed state."""

    def rest(model, loads, potentials=(), options=fem.SolverOptions(), initial=None):
        u = np.zeros((2, model.mesh.n_nodes, 2))
        return fem.Result(mesh=model.mesh, times=np.array([0.0, 1.0]), displacements=u, energies=np.zeros(2),
                          strain_energies=np.zeros(2), reactions=u, iterations=np.ones(1, int), converged=True,
                          stats={"stabilized_steps": 0})

    monkeypatch.setattr(fem, "solve", rest)


@pytest.fixture(autouse=True)
def serial_evaluations(monkeypatch):
    """The stage's process pool evaluates in this process, where the replaced solve is."""
    monkeypatch.setattr(optimizer, "ProcessExecutor", lambda workers: optimizer.SerialExecutor())


def test_a_docking_stage_whose_solves_fail_fails_with_their_status(tmp_path, failing_solves):
    with pytest.raises(demo.StageFailed, match=r"upper solve failed: time budget at t = .*; lower solve failed"):
        demo._docking(QUICK, tmp_path, {})


def test_an_optimize_stage_where_no_evaluation_succeeded_fails(tmp_path, failing_solves):
    with pytest.raises(demo.StageFailed, match=r"upper: no evaluation succeeded: all 9 failed \(the first: "
                                               r"status 'failed: time budget"):
        demo._optimize(QUICK, tmp_path, {})


def test_a_demo_whose_solves_fail_exits_1_and_its_table_says_failed(tmp_path, failing_solves, monkeypatch):
    monkeypatch.setattr(demo, "STAGES", tuple(s for s in demo.STAGES if s.name in ("docking", "optimize")))
    summary = demo.run(argparse.Namespace(quick=True, out=tmp_path))
    assert not summary["ok"] and summary["_exit_code"] == 1
    docking, optimize = summary["stages"]
    assert not docking["ok"] and docking["error"].startswith("StageFailed: upper solve failed: time budget")
    assert not optimize["ok"] and optimize["error"] == "skipped: needs docking, which failed"
    clearances = [row for row in summary["paper_table"] if "clearance" in row["quantity"]]
    assert len(clearances) == 2 and all(row["this_run"] == "failed" for row in clearances), clearances
    assert "| minimum docking clearance, upper male into lower female, mm | 1.3 | failed |" in (
        tmp_path / "report.md").read_text()


def test_the_table_says_failed_for_a_failed_optimisation_not_the_uniform_designs_clearances():
    done = {"docking": {"clearances": {"upper_into_lower_mm": 1.0, "lower_into_upper_mm": 2.0}}}
    rows = {row["quantity"]: row["this_run"] for row in demo.paper_table(done, failed=["optimize"])}
    assert rows["minimum docking clearance, upper male into lower female, mm"] == "failed"
    assert rows["minimum docking clearance, lower male into upper female, mm"] == "failed"
    assert rows["best objective by generation (Eq. 4, mm^2), upper / lower"] == "failed"
    assert rows["model vs specimen, mean marker displacement error (6 markers), mm"] is None  # not run


def test_the_optimize_stage_reruns_into_its_folder_with_fresh_logs(tmp_path, resting_solves):
    for _ in range(2):
        result = demo._optimize(QUICK, tmp_path, {})
        assert set(result["positions"]) == {"upper", "lower"}
    for position in ("upper", "lower"):
        records = [json.loads(line) for line in (tmp_path / f"{position}.jsonl").read_text().splitlines()]
        assert [r["type"] for r in records] == ["header"] + ["eval"] * result["positions"][position]["evaluations"]
