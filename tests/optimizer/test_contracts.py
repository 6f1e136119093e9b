"""Contracts with the rest of the project: import hygiene and the docking plug-in."""

import json
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from models.docking import REVISION, DockingParams, check_samples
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


def test_the_timeout_reaches_a_docking_model_that_takes_a_budget_and_spares_one_that_does_not(
        monkeypatch, tmp_path, capsys):
    budgets = []

    def with_budget(x, position, max_seconds=None):
        budgets.append(max_seconds)
        return _fake_evaluate(x, position)

    for evaluate in (with_budget, _fake_evaluate):
        fake = types.ModuleType("models.docking")
        fake.evaluate = evaluate
        monkeypatch.setitem(sys.modules, "models.docking", fake)
        argv = ["optimize", "--objective", "docking", "--position", "upper", "--generations", "1", "--children", "4",
                "--population", "2", "--workers", "1", "--timeout", "30", "--json",
                "--out", str(tmp_path / evaluate.__name__)]
        assert main(argv) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["evaluations"] == 5 and not any(f["status"] == "failed" and "TypeError" in f["reason"]
                                                   for f in out["failures"])
    assert budgets == [30.0] * 5
    monkeypatch.setitem(sys.modules, "models.docking", types.SimpleNamespace(evaluate=with_budget))
    make_objective("docking", position="lower")(np.full(8, 5.0))
    assert budgets[-1] is None  # no timeout, no budget


def test_bench_runs_a_docking_model_when_there_is_one(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("models.docking")
    fake.evaluate = _fake_evaluate
    # The bench's paper-size run goes through a process pool, whose workers start afresh (a fork server):
    # the objective pickles by reference to this test module, which they import from the same sys.path.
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


_CONTACTS = []  # contact_mid_nodes of each call of the fake docking model
_STEPS = []  # (load steps, corner size, friction, slip length) of each call of the fake docking model
_WIRES = []  # MechanismParams.wire_offsets of each call of the fake docking model


def _fake_evaluate_with_options(x, position, params=None, samples=1):
    # A docking model that reports the options it was called with in its value (no params: the defaults).
    params = params or DockingParams()
    _CONTACTS.append(params.contact_mid_nodes)
    _STEPS.append((params.steps, params.corner_size, params.friction, params.slip_length))
    _WIRES.append(params.mechanism.wire_offsets)
    return {"objective": float(np.sum((x - 5.0) ** 2) + 100 * params.current + 10 * params.mesh_size + samples),
            "status": "ok"}


def test_the_docking_model_options_reach_evaluate_and_identify_the_run(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("models.docking")
    fake.evaluate, fake.DockingParams, fake.check_samples, fake.REVISION = (_fake_evaluate_with_options, DockingParams,
                                                                           check_samples, REVISION)
    monkeypatch.setitem(sys.modules, "models.docking", fake)
    run = ["optimize", "--objective", "docking", "--position", "lower", "--generations", "1", "--children", "4",
           "--population", "2", "--workers", "1", "--json"]
    assert main([*run, "--current", "0.3", "--mesh-size", "0.6", "--samples", "4", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["best_by_generation"][0] == pytest.approx(100 * 0.3 + 10 * 0.6 + 4)  # X0 is the uniform design
    assert out["docking"] == {"revision": REVISION, "current": 0.3, "mesh_size": 0.6, "samples": 4}
    header = json.loads((tmp_path / "evaluations.jsonl").read_text().splitlines()[0])
    assert header["docking"] == out["docking"]
    # A resume with other model options is another run, and refused.
    assert main([*run, "--current", "0.3", "--mesh-size", "0.6", "--samples", "2", "--resume",
                 "--out", str(tmp_path)]) == 2
    assert "docking: log has" in capsys.readouterr().err
    # The winner and X0 again at half the element size, with the run's other options.
    assert main([*run, "--current", "0.3", "--mesh-size", "0.6", "--samples", "4", "--check-half-mesh",
                 "--out", str(tmp_path / "checked")]) == 0
    checked = json.loads(capsys.readouterr().out)
    fine = 100 * 0.3 + 10 * 0.3 + 4
    assert checked["half_mesh"]["mesh_size_mm"] == pytest.approx(0.3)
    assert checked["half_mesh"]["x0"] == pytest.approx(fine)
    assert checked["half_mesh"]["best"] == pytest.approx(fine + np.sum((np.array(checked["best_x"]) - 5.0) ** 2))
    # Without options the model's own defaults are used, and the header names only the model's revision.
    assert main([*run, "--out", str(tmp_path / "defaults")]) == 0
    d = DockingParams()
    assert json.loads(capsys.readouterr().out)["best_by_generation"][0] == pytest.approx(
        100 * d.current + 10 * d.mesh_size + 1)
    log = tmp_path / "defaults" / "evaluations.jsonl"
    assert json.loads(log.read_text().splitlines()[0])["docking"] == {"revision": REVISION}
    assert main([*run, "--resume", "--out", str(tmp_path / "defaults")]) == 0
    assert json.loads(capsys.readouterr().out)["evaluated"] == 0  # all of it read back from the log
    # Logs of earlier models are refused, with the chords as well: before revisions were named, the chords
    # (no entry) and the mid nodes (the contact named); the chords now have the patch ends of revision 3.
    lines = log.read_text().splitlines()
    for old, flags in (({}, []), ({}, ["--contact", "chords"]), ({"docking": {"contact": "mid-nodes"}}, [])):
        head = {k: v for k, v in json.loads(lines[0]).items() if k != "docking"}
        log.write_text("\n".join([json.dumps({**head, **old}), *lines[1:]]) + "\n")
        assert main([*run, *flags, "--resume", "--out", str(tmp_path / "defaults")]) == 2
        assert "docking: log has" in capsys.readouterr().err
    assert main([*run, "--contact", "chords", "--out", str(tmp_path / "chords")]) == 0
    assert _CONTACTS[-1] is False  # the model was called with the chords
    header = json.loads((tmp_path / "chords" / "evaluations.jsonl").read_text().splitlines()[0])
    assert header["docking"] == {"revision": REVISION, "contact": "chords"}
    # The load steps (with friction part of the resolution), the grading, the friction and its slip length
    # reach the model and name the run.
    assert main([*run, "--steps", "20", "--corner-size", "0.25", "--friction", "0.5", "--slip-length", "0.004",
                 "--out", str(tmp_path / "steps")]) == 0
    assert _STEPS[-1] == (20, 0.25, 0.5, 0.004) != (DockingParams.steps, DockingParams.corner_size,
                                                     DockingParams.friction, DockingParams.slip_length)
    header = json.loads((tmp_path / "steps" / "evaluations.jsonl").read_text().splitlines()[0])
    assert header["docking"] == {"revision": REVISION, "steps": 20, "corner_size": 0.25, "friction": 0.5,
                                 "slip_length": 0.004}
    # A wire out of its channel: the offsets reach the model's mechanism, name the run, and a resume with
    # level wires is refused.
    capsys.readouterr()
    assert main([*run, "--wire-offsets", "0,0:0.3,-0.1", "--out", str(tmp_path / "wires")]) == 0
    assert json.loads(capsys.readouterr().out)["docking"]["wire_offsets"] == [[0.0, 0.0], [0.3, -0.1]]
    assert _WIRES[-1] == ((0.0, 0.0), (0.3, -0.1)) and _STEPS[-1] == (DockingParams.steps, None, 1.0, None)
    header = json.loads((tmp_path / "wires" / "evaluations.jsonl").read_text().splitlines()[0])
    assert header["docking"] == {"revision": REVISION, "wire_offsets": [[0.0, 0.0], [0.3, -0.1]]}
    assert main([*run, "--wire-offsets", "0,0:0.3,-0.1", "--resume", "--out", str(tmp_path / "wires")]) == 0
    assert json.loads(capsys.readouterr().out)["evaluated"] == 0
    assert main([*run, "--resume", "--out", str(tmp_path / "wires")]) == 2
    assert "docking: log has" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--objective", "quadratic", "--samples", "3"], "--samples: objective = 'quadratic' takes no model options"),
    (["--objective", "quadratic", "--contact", "chords"], "--contact: objective = 'quadratic' takes no model options"),
    (["--objective", "rastrigin", "--current", "0.4", "--mesh-size", "0.6"],
     "--current, --mesh-size: objective = 'rastrigin' takes no model options; valid: objective = 'docking'"),
    (["--objective", "docking", "--samples", "0"], "samples = 0 is invalid; valid range: an integer in [1, inf)"),
    (["--objective", "docking", "--mesh-size", "-1"], "mesh_size = -1.0 is invalid"),
    (["--objective", "docking", "--steps", "0"], "steps = 0 is invalid; valid range: an integer in [1, inf)"),
    (["--objective", "quadratic", "--steps", "20"], "--steps: objective = 'quadratic' takes no model options"),
    (["--objective", "docking", "--corner-size", "2"], "corner_size = 2.0 is invalid; valid range: (0, 1] or None"),
    (["--objective", "docking", "--friction", "-1"], "friction = -1.0 is invalid; valid range: [0, inf)"),
    (["--objective", "docking", "--slip-length", "0"],
     "slip_length = 0.0 is invalid; valid range: (0, inf) mm or None"),
    (["--objective", "quadratic", "--slip-length", "0.004"],
     "--slip-length: objective = 'quadratic' takes no model options"),
    (["--objective", "quadratic", "--wire-offsets", "0,0:0.3,0"],
     "--wire-offsets: objective = 'quadratic' takes no model options"),
    (["--objective", "docking", "--wire-offsets", "0.3"], "--wire-offsets = '0.3' is invalid"),
    (["--objective", "docking", "--wire-offsets", "0,0:9,0"], "wire_offsets = ((0.0, 0.0), (9.0, 0.0)) is invalid"),
])
def test_bad_model_options_are_refused_before_any_evaluation(tmp_path, capsys, argv, message):
    assert main(["optimize", *argv, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "evaluations.jsonl").exists()


def _fake_evaluate_with_wires(x, position, params=None, samples=1):
    # X0 is the uniform design at 0; a wire offset of the upper wire's left anchor (+ up) worsens X0 and
    # improves every other design by 1000 x the offset: only that move lets another design beat X0.
    params = params or DockingParams()
    lift = 0.0 if params.mechanism.wire_offsets is None else params.mechanism.wire_offsets[1][0]
    return {"objective": float(np.sum((x - 5.0) ** 2) + (1000 if np.allclose(x, 5.0) else -1000) * lift),
            "status": "ok"}


def test_the_wire_spread_check_solves_both_designs_under_every_offset_and_counts_the_best_s_wins(monkeypatch):
    from models.docking import WIRE_TOLERANCE, wire_variants
    from optimizer.evaluation import make_executor
    from puzzlebot.commands.optimize import check_wire_spread

    fake = types.ModuleType("models.docking")
    fake.evaluate, fake.DockingParams, fake.check_samples, fake.REVISION = (_fake_evaluate_with_wires, DockingParams,
                                                                           check_samples, REVISION)
    fake.WIRE_TOLERANCE, fake.wire_variants = WIRE_TOLERANCE, wire_variants
    monkeypatch.setitem(sys.modules, "models.docking", fake)
    x0, best = np.full(8, 5.0), np.array([5.1, 4.9, 5.0, 5.1, 4.9, 5.0, 5.0, 5.0])
    executor = make_executor(1)
    check = check_wire_spread("upper", {}, best, x0, executor)
    executor.close()
    assert check["offset_mm"] == WIRE_TOLERANCE and len(check["wire_offsets_mm"]) == 9
    lift = np.array([o[1][0] for o in check["wire_offsets_mm"]])
    assert sorted(lift.tolist()) == pytest.approx([-0.3] + [0.0] * 7 + [0.3])
    assert check["x0"] == pytest.approx(1000 * lift)
    assert check["best"] == pytest.approx(0.04 - 1000 * lift)
    assert check["best_wins"] == 1  # the upper wire's left anchor up, and nothing else
