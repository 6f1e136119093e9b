"""The calibration engine's statistics by Monte Carlo on the cheap `Toy` model (independent Gaussian noise):
interval coverage, the interval's chi2 scaling, the false-claim rate under the null, the fitted fit's
goodness-of-fit p-value; and its refusals of bad input. Each check fails a one-line change of the engine
that the engine tests passed (runs/review/calibration.md, finding 6: 68 % intervals labelled 95 %, no
Bonferroni correction, no chi2 scaling, the fitted parameters not subtracted from the degrees of freedom).

Monte Carlo error: about +-1.5 % on a coverage near 95 % with 250 draws.
"""

import numpy as np
import pytest
from scipy import stats
from test_calibration_engine import Toy  # tests/models/test_calibration_engine.py

from models.calibration import ALPHA, Calibration, Observations
from models.effects import Param

SIGMA = 0.01
TRUTH = {"shift.dx": 0.05, "shift.dy": -0.03}


def _noisy(truth, rng, noise=SIGMA, declared=SIGMA):
    m = Toy()
    return Toy(m.predict(truth) + rng.normal(0.0, noise, len(m.observations.values)), declared)


def _coverage(noise, declared, draws=250):
    rng, covered = np.random.default_rng(7), 0
    for _ in range(draws):
        fit = Calibration(_noisy(TRUTH, rng, noise, declared), workers=1).fit(["shift"], refine=False)
        covered += all(lo <= TRUTH[k] <= hi for k, (lo, hi) in zip(fit.keys, fit.ci95))
    return covered / draws


def test_the_95_percent_intervals_cover_the_truth_95_percent_of_the_time():
    # both parameters of the frame shift at once: 0.95^2 = 0.90 if they were independent (they nearly are)
    assert 0.86 <= _coverage(SIGMA, SIGMA) <= 0.95


def test_intervals_widen_with_a_fit_worse_than_the_declared_noise():
    # noise twice the declared sigma: chi2 / (n - k) near 4 scales the covariance, and the intervals keep
    # their coverage (without the scaling they would cover about 0.68^2 of the time)
    assert _coverage(2 * SIGMA, SIGMA) >= 0.84


@pytest.mark.parametrize("bias_sd", [1.0, 5.0])
def test_an_interval_keeps_its_coverage_when_the_model_carries_a_known_error(bias_sd):
    """A line y = a x whose model carries the error vector b, declared as its `systematic`: the fit is
    biased by bias_sd standard deviations of a, and its 95 % interval still covers the truth at least
    95 % of the time. Added in quadrature instead, it covers 0.88 at 1 SD and 0.64 at 5 (the review,
    2000 draws); linearly about 0.98."""
    from models.effects import Effect

    x, sig, truth = np.linspace(0.1, 1.0, 8), 0.1, 2.0
    b = -bias_sd * sig / np.sqrt(np.sum(x**2)) * x  # moves the fitted slope up by bias_sd of its SD

    class Line:
        effects = (Effect("slope", "a line's slope", (Param("a", "1", 0.0, (-10.0, 10.0), 0.1),)),)
        systematic = b

        def __init__(self, y):
            self.observations = Observations(values=y, sigma=np.full(8, sig),
                                             site=np.array([f"s{i}" for i in range(8)]),
                                             condition=np.full(8, "c"), component=np.full(8, "y"))

        def predict(self, v):
            return v.get("slope.a", 0.0) * x + b

    rng, covered, draws = np.random.default_rng(5), 0, 400
    for _ in range(draws):
        (lo, hi), = Calibration(Line(truth * x + rng.normal(0, sig, 8)), workers=1).fit(["slope"], refine=False).ci95
        covered += lo <= truth <= hi
    assert covered / draws >= 0.95


def test_under_the_null_the_false_claims_stay_within_the_family_wise_alpha():
    """Noise alone, 300 draws: a claim needs its chi2 drop past the Bonferroni-corrected likelihood-ratio
    threshold. Measured 0.003 (the review, 1000 draws); without the correction it is several times alpha."""
    rng, claims, p_values = np.random.default_rng(123), 0, []
    for _ in range(300):
        d = Calibration(_noisy({}, rng), workers=1).diagnose()
        claims += d["claimed"] is not None
        p_values.append(d["baseline"]["fit_p"])
    assert claims <= 2 * ALPHA * 300
    assert stats.kstest(p_values, "uniform").pvalue > 1e-3  # the baseline's chi2 p-value is uniform


def test_a_right_fits_goodness_of_fit_counts_its_parameters():
    """A fit of the true effect's two parameters leaves chi2 with n - 2 degrees of freedom: its p-values
    are uniform (with n degrees of freedom they would bunch toward 1)."""
    rng = np.random.default_rng(3)
    p_values = [Calibration(_noisy(TRUTH, rng), workers=1).fit(["shift"], refine=False).fit_p for _ in range(400)]
    assert stats.kstest(p_values, "uniform").pvalue > 1e-3


# -- bad input: refused naming it (runs/review/calibration.md, finding 5) -------------------------------------

def test_a_measured_value_or_sigma_that_is_not_finite_is_refused_naming_it():
    obs = Toy().observations
    values = obs.values.copy()
    values[3] = np.nan
    with pytest.raises(ValueError, match=r"Observations.values\[3\] = nan is invalid \(m1, 1, y\)"):
        Observations(values, obs.sigma, obs.site, obs.condition, obs.component)
    sigma = obs.sigma.copy()
    sigma[5] = np.inf
    with pytest.raises(ValueError, match=r"Observations.sigma\[5\] = inf is invalid .*valid: \(0, inf\)"):
        Observations(obs.values, sigma, obs.site, obs.condition, obs.component)


def test_a_model_that_returns_nan_fails_that_candidate_not_the_diagnosis():
    class NaNTip(Toy):
        def predict(self, v):
            out = super().predict(v)
            return np.full_like(out, np.nan) if v.get("tip.f", 0.0) else out

    rng = np.random.default_rng(0)
    data = _noisy({"soft.k": 0.1}, rng)
    d = Calibration(NaNTip(data.observations.values), workers=1).diagnose()
    assert d["verdict"] == "soft" and "tip.f" in d["failed"]


@pytest.mark.parametrize("kwargs, words", [
    (dict(step=0.0), "step = 0.0 is invalid; valid range: (0, inf)"),
    (dict(off=2.0), "off = 2.0 is invalid; valid range: [-0.5, 0.5]"),
    (dict(bounds=(0.5, -0.5)), "bounds = (0.5, -0.5) is invalid"),
])
def test_a_parameter_with_no_step_or_outside_its_bounds_is_refused(kwargs, words):
    args = dict(name="k", unit="1", off=0.0, bounds=(-0.5, 0.5), step=0.05) | kwargs
    with pytest.raises(ValueError, match=f"parameter 'k': {words}".replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]")):
        Param(**args)


def test_an_unknown_effect_is_named_with_the_valid_ones():
    cal = Calibration(Toy(), workers=1)
    for call in (lambda: cal.fit(["nosuch"]), lambda: cal.ladder(order=["nosuch"])):
        with pytest.raises(ValueError, match="effect 'nosuch' is not one of this model's; valid: soft, tip, shift"):
            call()


# -- displacements that share one reference reading (runs/review/calibration.md, finding 1) -------------------

LOOP = (0.5, 1.0, 1.5, 1.0, 0.5)  # five levels, as the benchmark's loading loop


def _shared_reference_data(truth, rng, declare_shared=True):
    """The marker format's noise: every level's displacement is a reading minus one reference reading, each
    reading of noise sigma / sqrt(2), so that a displacement has sigma and two levels share half of it."""
    m = Toy(levels=LOOP)
    n_sites = len(m.s)
    readings = rng.normal(0.0, SIGMA / np.sqrt(2), (len(LOOP) + 1, n_sites, 2))
    y = m.predict(truth) + (readings[1:] - readings[0]).ravel()
    data = Toy(y, SIGMA, LOOP)
    if declare_shared:
        o = data.observations
        data.observations = Observations(o.values, o.sigma, o.site, o.condition, o.component,
                                         shared=np.full(len(o.values), SIGMA**2 / 2))
    return data


def test_the_shared_reference_reading_is_whitened_out_of_the_claims_and_the_intervals():
    """Noise alone on a 5-level loop: treated as independent, 48 of 200 false claims (most of them a
    level-independent frame shift) and the frame shift's two intervals both covering it 57 % of the time.
    With `Observations.shared`: 1 of 200 and 91.5 % (measured)."""
    rng = np.random.default_rng(11)
    claims = sum(Calibration(_shared_reference_data({}, rng), workers=1).diagnose()["claimed"] is not None
                 for _ in range(200))
    assert claims <= 2 * ALPHA * 200 + 1
    rng, covered = np.random.default_rng(12), 0
    for _ in range(200):
        fit = Calibration(_shared_reference_data(TRUTH, rng), workers=1).fit(["shift"], refine=False)
        covered += all(lo <= TRUTH[k] <= hi for k, (lo, hi) in zip(fit.keys, fit.ci95))
    assert covered / 200 >= 0.85  # 0.95^2 for two nearly independent parameters


def test_without_the_shared_variance_the_same_data_make_false_claims():
    """The test above fails without the whitening: the same noise, declared independent."""
    rng = np.random.default_rng(11)
    claims = sum(Calibration(_shared_reference_data({}, rng, declare_shared=False), workers=1)
                 .diagnose()["claimed"] is not None for _ in range(200))
    assert claims > 5 * ALPHA * 200


def test_a_shared_variance_beyond_the_values_own_is_refused():
    obs = Toy().observations
    with pytest.raises(ValueError, match=r"Observations.shared\[0\] = 0.0002 is invalid; valid range: \[0, sigma"):
        Observations(obs.values, obs.sigma, obs.site, obs.condition, obs.component,
                     shared=np.full(len(obs.values), 2 * SIGMA**2))
