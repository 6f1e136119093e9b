"""The calibration engine on a cheap analytic model, and the measurement format (no FEM here)."""

import json
import re

import numpy as np
import pytest

from models.calibration import Calibration, Observations, error_summary
from models.effects import REGISTRY, Effect, EffectError, Param, check_values, describe, parse_assignment
from models.measurement import MeasurementError, Measurement, from_csv, from_json, load

SITES = [f"m{i}" for i in range(6)]
LEVELS = (1.0, 2.0)


class Toy:
    """Six 2D markers on a bending bar at two loads; effects: stiffness, a tip load, a frame shift.

    A fourth 'shadow' effect is a near copy of the stiffness with a different load dependence, so that
    the two tie on one level and separate on another.
    """

    effects = (
        Effect("soft", "bar softer by a factor", (Param("k", "1", 0.0, (-0.5, 0.5), 0.05),)),
        Effect("tip", "an extra tip load", (Param("f", "N", 0.0, (-1.0, 1.0), 0.1),)),
        Effect("shift", "frame offset", (Param("dx", "mm", 0.0, (-1, 1), 0.05), Param("dy", "mm", 0.0, (-1, 1), 0.05)),
               kind="measurement"),
        Effect("shadow", "softer, saturating with load", (Param("k", "1", 0.0, (-0.5, 0.5), 0.05),)),
    )

    def __init__(self, y=None, sigma=0.01, levels=LEVELS):
        self.levels = levels
        n = len(levels) * len(SITES) * 2
        self.s = np.linspace(0.2, 1.0, len(SITES))
        self.observations = Observations(
            values=np.zeros(n) if y is None else y, sigma=np.full(n, sigma),
            site=np.repeat(np.tile(SITES, len(levels)), 2),
            condition=np.repeat(np.repeat([f"{c:g}" for c in levels], len(SITES)), 2),
            component=np.tile(["x", "y"], len(levels) * len(SITES)))
        self.calls = 0

    def field(self, v, levels):
        out = []
        for P in levels:
            soft = 1 + v.get("soft.k", 0.0) + v.get("shadow.k", 0.0) * (1.5 - 0.5 * P)
            ux = soft * P * self.s**2 * (3 - self.s) / 2 + v.get("tip.f", 0.0) * self.s**3
            uy = 0.1 * soft * P * self.s + 0.5 * v.get("tip.f", 0.0) * self.s
            out.append(np.column_stack([ux + v.get("shift.dx", 0.0), uy + v.get("shift.dy", 0.0)]))
        return np.stack(out)

    def predict(self, v):
        self.calls += 1
        return self.field(v, self.levels).ravel()

    def probes(self):
        return [{"kind": "level", "current": 0.5}, {"kind": "level", "current": 3.0}]

    def predict_probe(self, v, probe):
        return self.field(v, [probe["current"]]).ravel()

    def describe_probe(self, probe):
        return f"load level {probe['current']}"


def toy_data(truth, sigma=0.01, seed=0, levels=LEVELS):
    m = Toy(levels=levels)
    y = m.predict(truth) + np.random.default_rng(seed).normal(0, sigma, len(m.observations.values))
    return Toy(y, sigma, levels)


@pytest.mark.parametrize("name, truth", [("soft", {"soft.k": 0.1}), ("tip", {"tip.f": -0.2}),
                                         ("shift", {"shift.dx": 0.05, "shift.dy": -0.03})])
def test_engine_recovers_a_hidden_effect(name, truth):
    diag = Calibration(toy_data(truth)).diagnose()
    best = diag["ranking"][0]
    assert diag["verdict"] == name and best["effect"] == name
    for key, v in truth.items():
        lo, hi = best["params"][key]["ci95"]
        assert abs(best["params"][key]["value"] - v) <= 0.1 * abs(v) or lo <= v <= hi
    assert best["error_after_mm"] < 1.5 * diag["baseline"]["noise_floor_mm"]


def test_engine_claims_nothing_without_an_effect():
    for seed in range(5):
        diag = Calibration(toy_data({}, seed=seed)).diagnose()
        assert diag["verdict"] is None and diag["claimed"] is None


def test_engine_reports_a_residual_outside_its_effects_as_unexplained():
    m = toy_data({})
    # a kink at one marker that no effect can make
    y = m.observations.values.copy()
    y[2 * 3] += 0.15
    y[len(y) // 2 + 2 * 3] += 0.3
    diag = Calibration(Toy(y)).diagnose()
    assert diag["verdict"] is None
    assert diag["left"]["concentrated_at"][0]["site"] == "m3"


def test_engine_names_the_measurement_that_separates_two_look_alikes():
    # on one level, 'soft' and 'shadow' are the same effect; the engine must say so and ask for another level
    diag = Calibration(toy_data({"soft.k": 0.1}, levels=(1.0,))).diagnose()
    assert diag["verdict"] is None
    assert any(set(p) == {"soft", "shadow"} for p in diag["indistinguishable"])
    sep = diag["separations"][0]["separate_by"]
    assert sep["measurement"].startswith("load level") and sep["separation_sigma"] > 3


def test_ladder_adds_two_hidden_effects_and_the_error_falls():
    cal = Calibration(toy_data({"soft.k": 0.1, "shift.dx": 0.04, "shift.dy": 0.0}))
    lad = cal.ladder()
    assert set(lad["effects"]) == {"soft", "shift"}
    errs = [s["mean_error_mm"] for s in lad["steps"]]
    assert all(a > b for a, b in zip(errs, errs[1:]))


def test_error_summary_is_the_mean_of_marker_error_norms():
    m = Toy()
    pred = np.zeros(len(m.observations.values))
    pred[0:2] = (0.3, 0.4)  # one marker 0.5 mm off at the first level
    e = error_summary(Toy(np.zeros_like(pred)).observations, pred)
    assert e["mean_error_mm"] == pytest.approx(0.5 / 12)
    assert e["max_error_mm"] == pytest.approx(0.5)
    assert e["concentrated_at"][0] == {"site": "m0", "condition": "1", "error_mm": pytest.approx(0.5), "share": 1.0}


@pytest.mark.parametrize("components", [1, 2, 3])
def test_the_noise_floor_is_the_mean_error_of_noise_alone(components):
    # Points of 1 (a slip), 2 (a marker) or 3 components, each component of one sigma: the mean norm of many
    # draws of pure noise against the chi distribution's mean the floor states.
    points, sigma = 20000, 0.05
    n = points * components
    obs = Observations(values=np.zeros(n), sigma=np.full(n, sigma), site=np.repeat(np.arange(points).astype(str),
                       components), condition=np.full(n, "1"), component=np.tile(np.arange(components), points))
    noise = np.random.default_rng(components).normal(0.0, sigma, n)
    drawn = error_summary(obs, noise)["mean_error_mm"]
    assert obs.noise_floor() == pytest.approx(drawn, rel=0.015)
    assert obs.noise_floor() == pytest.approx({1: sigma * np.sqrt(2 / np.pi), 2: sigma * np.sqrt(np.pi / 2),
                                               3: sigma * 2 * np.sqrt(2 / np.pi)}[components], rel=1e-12)


# -- registry ----------------------------------------------------------------------------------------

def test_registry_holds_the_required_effects_with_off_inside_bounds():
    names = {e.name for e in REGISTRY}
    assert {"beam_thickness", "shell_thickness", "sma_gain", "wire_imbalance", "wire_shift", "wire_tilt", "stiffening",
            "plane_strain", "gravity", "substrate_friction", "camera_scale", "camera_rotation",
            "camera_offset"} <= names
    for e in describe():
        assert e["description"] and e["params"]
        for p in e["params"]:
            assert p["bounds"][0] <= p["off"] <= p["bounds"][1] and p["unit"]
    assert {e.name for e in REGISTRY if e.kind == "measurement"} == {"camera_scale", "camera_rotation",
                                                                        "camera_offset"}


def test_effect_assignments_are_checked():
    assert parse_assignment("beam_thickness=0.1") == {"beam_thickness.offset_mm": 0.1}
    assert parse_assignment("gravity.gx_g=1") == {"gravity.gx_g": 1.0}
    for bad, word in (("nosuch=1", "unknown"), ("gravity=1", "NAME.PARAM"), ("beam_thickness=9", "bounds"),
                      ("plane_strain=0.5", "switch"), ("beam_thickness", "NAME=VALUE")):
        with pytest.raises(EffectError, match=word):
            parse_assignment(bad)
    with pytest.raises(EffectError, match="unknown"):
        check_values({"beam_thickness.nope": 1.0})


# -- measurement format ------------------------------------------------------------------------------

def _good():
    return {"format": "puzzlebot-measurement", "version": 1,
            "specimen": {"position": "upper", "design": [5, 5, 5, 5, 5, 5, 5, 5]},
            "actuation": {"currents_a": [0.2, 0.3]}, "noise_mm": 0.02,
            "markers": [{"id": "L1", "reference": [-12.0, 6.9], "measured": [[-11.4, 6.9], [-11.1, 6.9]]},
                        {"id": "R1", "reference": [13.0, 6.9], "measured": [[12.2, 6.9], [11.8, 7.0]],
                         "sigma_mm": 0.05}]}


def test_measurement_round_trips(tmp_path):
    m = from_json(_good())
    assert m.currents == (0.2, 0.3) and m.marker_ids == ("L1", "R1")
    np.testing.assert_allclose(m.sigma, [0.02, 0.05])
    np.testing.assert_allclose(m.displacement[1, 1], [-1.2, 0.1])
    back = load(m.save(tmp_path / "m.json"))
    np.testing.assert_allclose(back.measured, m.measured)
    assert back.position == "upper" and back.design == m.design


@pytest.mark.parametrize("edit, field", [
    (lambda o: o.update(version=2), "version"),
    (lambda o: o.update(format="other"), "format"),
    (lambda o: o["specimen"].update(position="middle"), "specimen.position"),
    (lambda o: o["specimen"].update(design=[5, 5, 5]), "specimen.design"),
    (lambda o: o["specimen"].update(design=[3, 5, 7, 5, 5, 5, 5, 5]), "specimen.design"),  # h1 < 3.5 mm: Eq. 5
    (lambda o: o["actuation"].update(currents_a=[]), "actuation.currents_a"),
    (lambda o: o["markers"][1].update(measured=[[1, 2]]), "markers[1].measured"),
    (lambda o: o["markers"][0].update(reference=[1, "a"]), "markers[0].reference[1]"),
    (lambda o: o["markers"][1].update(id="L1"), "markers[1].id"),
    (lambda o: o.pop("noise_mm"), "markers[0].sigma_mm"),
    (lambda o: o.pop("markers"), "markers"),
])
def test_malformed_measurements_name_the_field(edit, field):
    obj = _good()
    edit(obj)
    with pytest.raises(MeasurementError) as exc:
        from_json(json.loads(json.dumps(obj)))
    assert exc.value.field == field and field in str(exc.value)


def test_csv_import(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("marker,current_a,x_ref_mm,y_ref_mm,x_mm,y_mm,sigma_mm\n"
                 "L1,0.2,-12,6.9,-11.4,6.9,0.03\nL1,0.3,-12,6.9,-11.1,6.9,0.03\n"
                 "R1,0.2,13,6.9,12.2,6.9,\nR1,0.3,13,6.9,11.8,7.0,\n")
    m = from_csv(p, "upper", [5] * 8, noise_mm=0.02)
    assert m.currents == (0.2, 0.3) and isinstance(m, Measurement)
    np.testing.assert_allclose(m.sigma, [0.03, 0.02])
    np.testing.assert_allclose(m.measured[1, 1], [11.8, 7.0])
    with pytest.raises(MeasurementError, match="sigma_mm"):
        from_csv(p, "upper", [5] * 8)  # R1 has no sigma and no default: nothing is guessed
    (tmp_path / "bad.csv").write_text("marker,current_a,x_ref_mm,y_ref_mm,x_mm\nL1,0.2,1,2,3\n")
    with pytest.raises(MeasurementError, match="y_mm"):
        from_csv(tmp_path / "bad.csv", "upper", [5] * 8)
    # A marker has one reference and one sigma: rows that disagree are refused, not overwritten.
    head = "marker,current_a,x_ref_mm,y_ref_mm,x_mm,y_mm,sigma_mm\n"
    for rows, field in (("L1,0.2,-12,6.9,-11.4,6.9,0.03\nL1,0.3,-12.5,6.9,-11.1,6.9,0.03\n", "x_ref_mm, y_ref_mm"),
                        ("L1,0.2,-12,6.9,-11.4,6.9,0.03\nL1,0.3,-12,6.9,-11.1,6.9,0.05\n", "sigma_mm")):
        (tmp_path / "two.csv").write_text(head + rows)
        with pytest.raises(MeasurementError, match=rf"\(csv line 3\) {field}"):
            from_csv(tmp_path / "two.csv", "upper", [5] * 8)


def test_an_effect_the_model_cannot_evaluate_is_ranked_last_and_never_claimed():
    class Broken(Toy):
        def predict(self, v):
            if v.get("tip.f", 0.0):
                raise RuntimeError("no solution")
            return super().predict(v)

    data = toy_data({"soft.k": 0.1})
    diag = Calibration(Broken(data.observations.values)).diagnose()
    assert diag["verdict"] == "soft"
    assert "tip.f" in diag["failed"]
    assert diag["ranking"][-1]["effect"] == "tip" or diag["ranking"][-1]["error_after_mm"] >= \
        diag["ranking"][0]["error_after_mm"]


def test_draws_of_the_models_own_error_widen_the_interval_by_their_rms_shift():
    # a line y = a x; the model's own error is 0.05 x: as one vector it shifts a by 0.05, a bias added to
    # the half-width; as equally likely draws (+-0.05 x) it is a standard deviation of 0.05 in a, i.e.
    # 1.96 x 0.05 at 95 % in quadrature
    x = np.linspace(0.1, 1.0, 8)

    class Line:
        effects = (Effect("slope", "a line's slope", (Param("a", "1", 0.0, (-10.0, 10.0), 0.1),)),)
        observations = Observations(values=2 * x + np.random.default_rng(0).normal(0, 0.1, 8), sigma=np.full(8, 0.1),
                                    site=np.array([f"s{i}" for i in range(8)]), condition=np.full(8, "c"),
                                    component=np.full(8, "y"))

        def __init__(self, systematic=None):
            if systematic is not None:
                self.systematic = systematic

        def predict(self, v):
            return v.get("slope.a", 0.0) * x

    def half(model):
        lo, hi = Calibration(model).fit(["slope"], refine=False).ci95[0]
        return (hi - lo) / 2

    h0 = half(Line())
    assert half(Line(0.05 * x)) == pytest.approx(h0 + 0.05)
    assert half(Line(np.stack([0.05 * x, -0.05 * x]))) == pytest.approx(np.hypot(h0, 1.959964 * 0.05))


class Wavy:
    """A response that turns within its bounds: ux = sin(4 x), uy = 0.3 x per site. Data made at x = 0.7,
    past the crest at pi / 8, have the ux of x = 0.08 as well, where a fit started at 0 stops (the shell
    offset moving the lattice past the markers does this)."""

    def __init__(self, truth=None, scan=11, sigma=0.01, seed=0):
        self.effects = (Effect("wave", "a non-monotone response",
                               (Param("x", "1", 0.0, (-1.0, 1.0), 0.1, scan=scan),)),)
        self.w = np.linspace(0.5, 1.5, 6)
        n = 12
        y = np.zeros(n) if truth is None else self.predict({"wave.x": truth})
        y = y + np.random.default_rng(seed).normal(0, sigma, n)
        self.observations = Observations(values=y, sigma=np.full(n, sigma), site=np.repeat(SITES, 2),
                                         condition=np.full(n, "1"), component=np.tile(["x", "y"], 6))

    def predict(self, v):
        x = v.get("wave.x", 0.0)
        return np.column_stack([self.w * np.sin(4 * x), 0.3 * self.w * x]).ravel()


def test_a_scanned_effect_is_fitted_where_its_response_has_turned():
    truth = 0.7
    diag = Calibration(Wavy(truth)).diagnose()
    best = diag["ranking"][0]["params"]["wave.x"]
    assert diag["verdict"] == "wave"
    assert abs(best["value"] - truth) < 0.01 and best["ci95"][0] < truth < best["ci95"][1], best
    # without the scan the same data stall at the crest nearest the start
    stalled = Calibration(Wavy(truth, scan=0)).diagnose()["ranking"][0]["params"]["wave.x"]["value"]
    assert abs(stalled - truth) > 0.2, stalled


def test_auxiliary_observations_enter_the_fit_but_not_the_error_metrics():
    obs = Observations(values=np.array([3.0, 4.0, 30.0, 40.0]), sigma=np.full(4, 0.1),
                       site=np.array(["m", "m", "bar", "bar"]), condition=np.full(4, "1"),
                       component=np.array(["x", "y", "x", "y"]), auxiliary=np.array([False, False, True, True]))
    err = error_summary(obs, np.zeros(4))
    assert err["mean_error_mm"] == pytest.approx(5.0) and err["max_error_mm"] == pytest.approx(5.0)
    assert err["chi2"] == pytest.approx((9 + 16 + 900 + 1600) / 0.01)
    assert [c["site"] for c in err["concentrated_at"]] == ["m"]
    with pytest.raises(ValueError, match="auxiliary"):
        Observations(values=np.zeros(2), sigma=np.ones(2), site=np.array(["a", "a"]), condition=np.full(2, "1"),
                     component=np.array(["x", "y"]), auxiliary=np.ones(2, bool))


def test_workers_evaluate_the_independent_points_elsewhere_and_change_nothing():
    """The baseline, the columns, the scans and the leading candidates' fits run in worker processes: the
    parent's model is called less, and the diagnosis is the same as with every evaluation in this process."""
    data = toy_data({"soft.k": 0.1})
    serial_model, pooled_model = Toy(data.observations.values), Toy(data.observations.values)
    serial = Calibration(serial_model, workers=1).diagnose()
    pooled = Calibration(pooled_model, workers=2).diagnose()
    assert pooled["model_evaluations"] == serial["model_evaluations"] == serial_model.calls
    assert pooled_model.calls <= serial_model.calls - len(Toy.effects)  # the columns were not made here
    assert [r["effect"] for r in pooled["ranking"]] == [r["effect"] for r in serial["ranking"]]
    assert pooled["ranking"][0]["params"] == serial["ranking"][0]["params"]
    lad1, lad2 = Calibration(Toy(data.observations.values), workers=1).ladder(), \
        Calibration(Toy(data.observations.values), workers=2).ladder()
    assert lad2["effects"] == lad1["effects"] and lad2["model_evaluations"] == lad1["model_evaluations"]
    with pytest.raises(ValueError, match="workers"):
        Calibration(serial_model, workers=0)


@pytest.mark.parametrize("kwargs, words", [(dict(noise_mm=0.0), "noise_mm = 0.0"),
                                           (dict(currents=(0.2, -0.1)), "currents[1] = -0.1")])
def test_a_synthetic_measurement_with_bad_noise_or_currents_is_refused_before_the_solve(kwargs, words):
    from models.docking_calibration import synthesize

    with pytest.raises(ValueError, match=re.escape(words)):
        synthesize({}, **kwargs)
