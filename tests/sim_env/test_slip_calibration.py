"""The gait's slip series against slip measurements: the format, the gait effects, known-parameter recovery.

The data come from `synthesize_slip`: the gait with a hidden effect, wire force gains of another draw than
the model runs (and than the draws that estimate its error), and slip-reading noise. Short runs: a 2 s
period and at most 2 cycles (4.5 simulated s, about 2.3 s of wall time); every run is cached per process
and shared by the tests below (the 1-cycle model reads the first cycle of the 2-cycle runs).
"""

import functools
import json

import numpy as np
import pytest

from models.calibration import FIT_ALPHA, Calibration
from models.effects import BY_NAME, GAIT_REGISTRY, EffectError, describe, parse_assignment
from models.measurement import MeasurementError
from models.slip_measurement import SCENARIOS, SlipMeasurement, from_gait_csv, from_json, load
from puzzlebot.cli import main
from sim_env.slip_calibration import GaitSlipModel, SlipConfig, synthesize_slip

PERIOD = 2.0  # s: the shortest period of the gait_period bounds, for short runs
NOISE = 0.02  # mm
# The ground friction hidden in the recovery tests' data. Under the elliptic cone 1.1 (against the scene's
# 0.8) moved two cycles' slips by less than the model's own error (baseline p = 0.08); 0.5 moves them by
# 0.1 mm, five times the noise.
HIDDEN_FRICTION = 0.5


@functools.cache
def _data(truth: tuple, seed: int, cycles: int) -> SlipMeasurement:
    return synthesize_slip(dict(truth), cycles=cycles, period=PERIOD, noise_mm=NOISE, seed=seed)


@functools.cache
def _diagnose(truth: tuple, seed: int, cycles: int) -> dict:
    return Calibration(GaitSlipModel(_data(truth, seed, cycles))).diagnose()


# -- format ------------------------------------------------------------------------------------------

def _good():
    return {"format": "puzzlebot-slip", "version": 1, "scenario": "collective",
            "gait": {"period_s": 4.0, "current_a": 0.5}, "cycles": [1, 2, 5], "noise_mm": 0.05,
            "positions": [{"name": "outer_1", "slip_mm": [1.0, 1.2, 1.9]},
                          {"name": "inner_3", "slip_mm": [0.3, 0.35, 0.5], "sigma_mm": 0.02}]}


def test_slip_measurement_round_trips(tmp_path):
    m = from_json(_good())
    assert m.cycles == (1, 2, 5) and m.positions == ("outer_1", "inner_3") and m.slip.shape == (3, 2)
    np.testing.assert_allclose(m.slip[:, 1], [0.3, 0.35, 0.5])
    np.testing.assert_allclose(m.sigma, [0.05, 0.02])
    back = load(m.save(tmp_path / "s.json"))
    np.testing.assert_array_equal(back.slip, m.slip)
    np.testing.assert_array_equal(back.sigma, m.sigma)
    assert (back.scenario, back.period, back.current, back.cycles) == ("collective", 4.0, 0.5, (1, 2, 5))


@pytest.mark.parametrize("edit, field", [
    (lambda o: o.update(version=2), "version"),
    (lambda o: o.update(format="puzzlebot-measurement"), "format"),
    (lambda o: o.update(scenario="solo"), "scenario"),
    (lambda o: o["gait"].pop("period_s"), "gait.period_s"),
    (lambda o: o["gait"].update(current_a=-0.5), "gait.current_a"),
    (lambda o: o.update(cycles=[]), "cycles"),
    (lambda o: o.update(cycles=[1, 1.5, 2]), "cycles[1]"),
    (lambda o: o.update(cycles=[2, 1, 5]), "cycles"),
    (lambda o: o["positions"][1].update(slip_mm=[0.3]), "positions[1].slip_mm"),
    (lambda o: o["positions"][0].update(slip_mm=[1.0, "x", 1.9]), "positions[0].slip_mm[1]"),
    (lambda o: o["positions"][1].update(name="outer_1"), "positions[1].name"),
    (lambda o: o.pop("noise_mm"), "positions[0].sigma_mm"),
    (lambda o: o["positions"][1].update(sigma_mm=0), "positions[1].sigma_mm"),
    (lambda o: o.pop("positions"), "positions"),
])
def test_malformed_slip_files_name_the_field(edit, field):
    obj = _good()
    edit(obj)
    with pytest.raises(MeasurementError) as exc:
        from_json(json.loads(json.dumps(obj)))
    assert exc.value.field == field and f"'{field}'" in str(exc.value)


def test_the_gait_table_imports(tmp_path):
    from puzzlebot.commands.gait import _write_csv
    from sim_env.gait import GaitResult

    names = ("outer_1", "inner_2", "inner_3", "outer_4")
    slip = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 0.4, 0.3, 0.4], [1.2, 0.5, 0.35, 0.5]]) * 1e-3  # m
    res = GaitResult(names=names, rows=("outer", "inner", "inner", "outer"), lock_height=np.full(4, 0.018),
                     slip=slip, lift=np.zeros_like(slip), poses=np.zeros((3, 2, 3)),
                     disconnected_at=(None,) * 4, sim_seconds=8.5, wall_seconds=4.0)
    path = _write_csv(res, tmp_path / "gait_single.csv")
    m = from_gait_csv(path, period=4.0, current=0.5, noise_mm=0.05)
    assert m.scenario == "single" and m.positions == names and m.cycles == (1, 2)  # row 0 (settled) dropped
    np.testing.assert_allclose(m.slip, slip[1:] * 1e3)
    out = tmp_path / "s.json"
    assert main(["calibrate", "import", "--kind", "slip", "--csv", str(path), "--period", "4", "--current", "0.5",
                 "--noise-mm", "0.05", "--out", str(out), "--json"]) == 0
    np.testing.assert_array_equal(load(out).slip, m.slip)
    assert main(["calibrate", "import", "--kind", "slip", "--csv", str(path), "--out", str(out), "--json"]) == 2
    with pytest.raises(MeasurementError, match="scenario"):
        from_gait_csv(path.rename(tmp_path / "run.csv"), period=4.0, current=0.5, noise_mm=0.05)
    (tmp_path / "bad.csv").write_text("cycle,module0_x_mm\n0,0.1\n1,0.2\n")
    with pytest.raises(MeasurementError, match="_slip_mm"):
        from_gait_csv(tmp_path / "bad.csv", period=4.0, current=0.5, noise_mm=0.05, scenario="single")


# -- effects ----------------------------------------------------------------------------------------

def test_gait_effects_are_a_registry_of_their_own():
    from sim_env.gait import SCENARIOS as GAIT_SCENARIOS
    from sim_env.scene import SceneParams

    assert SCENARIOS == GAIT_SCENARIOS
    gait = {e["name"]: e for e in describe(GAIT_REGISTRY)}
    assert set(gait) == {"ground_friction", "interlock_stiffness_scale", "gait_period"}
    assert not set(gait) & set(BY_NAME)  # the docking diagnosis never sees them
    for e in gait.values():
        (p,) = e["params"]
        assert e["description"] and p["unit"] and p["bounds"][0] < p["off"] < p["bounds"][1]
    assert gait["ground_friction"]["params"][0]["off"] == SceneParams().ground_friction
    assert parse_assignment("ground_friction=1.1", GAIT_REGISTRY) == {"ground_friction.mu": 1.1}
    with pytest.raises(EffectError, match="unknown"):
        parse_assignment("ground_friction=1.1")  # not a docking effect
    with pytest.raises(EffectError, match="bounds"):
        parse_assignment("gait_period=10", GAIT_REGISTRY)


def test_the_gait_model_config_reads_gait_effects_only(tmp_path):
    cfg = tmp_path / "gait.toml"
    cfg.write_text("[model]\nseed = 4\ngain_seeds = 2\n\n[effects.ground_friction]\nmu = 1.2\n")
    assert SlipConfig.from_toml(cfg) == SlipConfig(seed=4, gain_seeds=2, effects={"ground_friction.mu": 1.2})
    cfg.write_text("[model]\nmesh_size = 0.8\n")
    with pytest.raises(ValueError, match="mesh_size"):
        SlipConfig.from_toml(cfg)
    cfg.write_text("[effects.beam_thickness]\noffset_mm = 0.1\n")
    with pytest.raises(EffectError, match="beam_thickness"):
        SlipConfig.from_toml(cfg)


def test_the_model_runs_the_files_gait_and_says_which_position_it_lacks():
    data = _data((("ground_friction.mu", HIDDEN_FRICTION),), 1, 2)  # the recovery test's: its runs are then cached
    bad = SlipMeasurement(scenario="collective", period=PERIOD, current=data.current, cycles=(1,),
                          positions=("outer_1", "middle"), slip=np.zeros((1, 2)), sigma=np.full(2, NOISE))
    with pytest.raises(MeasurementError, match=r"positions\[1\]\.name"):
        GaitSlipModel(bad)
    model = GaitSlipModel(data)
    gp = next(e for e in model.effects if e.name == "gait_period").params[0]
    assert gp.off == PERIOD  # off at the recorded period, not the registry's 4 s
    # the wire-gain draw is a real model error, largest where the slip is largest
    assert np.all(model.model_error > 0)
    assert model.observations.sigma.min() > NOISE
    assert "ground_friction" not in json.dumps(data.to_json())


# -- recovery -------------------------------------------------------------------------------------

def test_a_hidden_ground_friction_is_ranked_first_and_recovered():
    truth = HIDDEN_FRICTION
    diag = _diagnose((("ground_friction.mu", truth),), 1, 2)
    best = diag["ranking"][0]
    assert best["effect"] == "ground_friction", [r["effect"] for r in diag["ranking"]]
    assert diag["verdict"] == "ground_friction"
    got = best["params"]["ground_friction.mu"]
    lo, hi = got["ci95"]
    assert lo <= truth <= hi, got
    assert not lo <= 0.8 <= hi  # the interval excludes the scene's friction: a value is recovered
    assert hi - lo < 0.5
    assert diag["baseline"]["fit_p"] < FIT_ALPHA <= best["fit_p"]
    assert best["error_after_mm"] < 0.6 * diag["baseline"]["mean_error_mm"]


def test_no_hidden_effect_is_consistent_with_the_noise():
    diag = _diagnose((), 2, 1)
    assert diag["verdict"] is None and diag["claimed"] is None
    assert diag["status"] == "consistent with the noise"
    assert diag["baseline"]["fit_p"] >= FIT_ALPHA


# -- CLI ------------------------------------------------------------------------------------------

def test_cli_synthesize_compare_diagnose_slip(tmp_path, capsys):
    # the recovery test's data and model: every run is in the process cache
    _diagnose((("ground_friction.mu", HIDDEN_FRICTION),), 1, 2)
    f = tmp_path / "slip.json"
    assert main(["calibrate", "synthesize", "--kind", "slip", "--effect", f"ground_friction={HIDDEN_FRICTION}",
                 "--cycles", "2", "--period", str(PERIOD), "--noise-mm", str(NOISE), "--seed", "1", "--out", str(f),
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"file": str(f), "positions": 4, "cycles": 2}
    assert json.loads(f.read_text())["format"] == "puzzlebot-slip"
    np.testing.assert_array_equal(load(f).slip, _data((("ground_friction.mu", HIDDEN_FRICTION),), 1, 2).slip)

    assert main(["calibrate", "compare", "--data", str(f), "--out", str(tmp_path / "c"), "--json"]) == 0
    cmp = json.loads(capsys.readouterr().out)
    assert (tmp_path / "c" / "compare.png").stat().st_size > 0
    assert [p["name"] for p in cmp["positions"]] == ["outer_1", "inner_2", "inner_3", "outer_4"]
    for p in cmp["positions"]:
        assert p["mean_error_mm"] <= p["rms_error_mm"] <= p["max_error_mm"]
        assert len(p["measured_mm"]) == len(p["predicted_mm"]) == 2
    # less friction than the model's: the model under-predicts the slip everywhere
    assert all(np.mean(np.subtract(p["predicted_mm"], p["measured_mm"])) < 0 for p in cmp["positions"])

    assert main(["calibrate", "diagnose", "--data", str(f), "--out", str(tmp_path / "d"), "--json"]) == 0
    diag = json.loads(capsys.readouterr().out)
    assert diag["verdict"] == "ground_friction" and (tmp_path / "d" / "diagnose.json").exists()
    assert diag["ranking"][0]["params"]["ground_friction.mu"]["unit"] == "1"

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**json.loads(f.read_text()), "format": "slip"}))
    assert main(["calibrate", "diagnose", "--data", str(bad), "--out", str(tmp_path / "b"), "--json"]) == 2
    err = capsys.readouterr().err
    assert "'format'" in err and "puzzlebot-slip" in err and "puzzlebot-measurement" in err
