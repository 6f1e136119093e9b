"""`puzzlebot bench optimizer` at smoke size: the JSON contract and the figure; `bench calibration`'s options."""

import json

from puzzlebot.cli import main

METHODS = {"random_search", "random_search_pop1", "random_search_phi_g", "cmaes", "differential_evolution",
           "uniform_sampling", "nelder_mead"}


def test_bench_optimizer_smoke(tmp_path, capsys):
    # The synthetic suite only: on the docking objective every method runs 256 FEM solves (the benchmark's job).
    argv = ["bench", "optimizer", "--seeds", "1", "--repeats", "1", "--skip-executor-timings",
            "--objectives", "quadratic", "rastrigin", "rosenbrock", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["methods"]) == METHODS
    objectives = {"quadratic", "rastrigin", "rosenbrock"}
    for entry in out["methods"].values():
        assert set(entry["per_objective"]) == objectives
        for s in entry["per_objective"].values():
            # best-so-far curves never rise, so neither do their medians
            assert s["median_best_at_256"] <= s["median_best_at_128"] <= s["median_best_at_64"]
            assert s["q25_best_at_256"] <= s["median_best_at_256"] <= s["q75_best_at_256"]
            assert s["median_best_at_256"] >= 0.0  # every synthetic optimum is 0
    assert out["executors"] == {}
    assert (tmp_path / "convergence.png").stat().st_size > 1000
    assert json.loads((tmp_path / "bench_optimizer.json").read_text())["seeds"] == 1


def test_bench_rejects_an_unknown_objective(tmp_path, capsys):
    argv = ["bench", "optimizer", "--seeds", "1", "--objectives", "sphere", "--out", str(tmp_path)]
    assert main(argv) == 2
    assert "objective = 'sphere' is not one of" in capsys.readouterr().err


def test_bench_calibration_refuses_an_unknown_effect_before_its_timed_diagnose(tmp_path, capsys, monkeypatch):
    # The timed diagnose takes minutes: a typo in the sweep's options must be refused before it.
    import models.docking_calibration

    def no_solve(*args, **kwargs):
        raise AssertionError("the bench solved before it read its options")

    monkeypatch.setattr(models.docking_calibration, "synthesize", no_solve)
    assert main(["bench", "calibration", "--effects", "beam_thicknes", "--out", str(tmp_path)]) == 2
    assert "--effects: 'beam_thicknes' is not an effect of the sweep; valid: beam_thickness" in capsys.readouterr().err
