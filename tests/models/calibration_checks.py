"""Checks shared by the docking calibration tests (a helper module, not a test file)."""

from models.effects import BY_NAME


def assert_found(diag: dict, name: str, truth: dict) -> None:
    """Ranked first, named (or tied with a look-alike and the tie reported), each parameter within 10 % of the
    truth or inside its interval, the error fallen to the noise floor, the effect's kind reported."""
    best = diag["ranking"][0]
    assert best["effect"] == name, [r["effect"] for r in diag["ranking"][:3]]
    assert diag["verdict"] == name or any(name in pair for pair in diag["indistinguishable"])
    for key, v in truth.items():
        got = best["params"][key]
        assert abs(got["value"] - v) <= 0.1 * abs(v) or got["ci95"][0] <= v <= got["ci95"][1], (key, got)
    # Falls, to the floor. (Not always from above it: substrate friction moves the markers by less than the
    # noise on average, and only the chi-square over the loop, which the verdict uses, sees it.)
    assert best["error_after_mm"] < diag["baseline"]["mean_error_mm"]
    # the floor is an expectation; one noise draw lands within +-15 % of it
    assert best["error_after_mm"] <= 1.15 * diag["baseline"]["noise_floor_mm"]
    assert best["kind"] == [BY_NAME[name].kind]
