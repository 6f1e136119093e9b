"""Calibration benchmark: diagnose over the whole registry on a 6-marker, 2-level file, and the hidden-effect sweep.

First `--repeats` cold diagnoses (default 1; a fresh `Calibration` and an empty solve cache each) of a
file with a hidden beam thickness offset (two levels, 0.02 mm noise): the time the issue's target
(< 2 minutes on 2 cores) is about. Each takes turns with its peer, one cold model evaluation of the
same file, so that `diagnose_over_evaluation` (the diagnose's cost in evaluations) comes from the same run. Then, unless
--no-sweep, every effect of the registry is hidden in turn at a realistic magnitude (`REALISTIC`) in
data from the finer data mesh, read through a loading and unloading loop (`SWEEP_CURRENTS`) with
0.01 mm noise, and diagnosed: its rank, fitted against true value, error before and after, noise
floor. The results so far are rewritten after each case.
"""

from __future__ import annotations

import argparse
import logging
import time

log = logging.getLogger("puzzlebot")

TIMED_NOISE = 0.02  # mm: the timed diagnose's file (the synthesize default)
SWEEP_NOISE = 0.01  # mm: the sweep's; substrate friction (mu = 1) is ranked first at it but named only at 0.005
HELP = "diagnose over the registry: runtime of one diagnose, and recovery of every hidden effect"
REPEATS = 1
REPEATS_HELP = ("cold diagnoses timed (a fresh engine and an empty solve cache each, no warm-up: 1-2.5 min each), "
                "each in turn with one cold model evaluation; the median is reported")

# A realistic magnitude of each effect ('effect.param' -> value) and why.
REALISTIC = {
    "beam_thickness": {"beam_thickness.offset_mm": 0.1},          # the paper's measured mould error
    "shell_thickness": {"shell_thickness.offset_mm": 0.27},       # FDM mould, 0.4 mm nozzle (off the scan grid)
    "sma_gain": {"sma_gain.gain": 0.85},                          # coil batch / ambient temperature
    "wire_imbalance": {"wire_imbalance.d": 0.2},                  # wire lengths off by ~ 20 %
    "wire_shift": {"wire_shift.dy_mm": 1.0},                      # a wire out of its channel
    "wire_tilt": {"wire_tilt.dy_mm": 1.0},                        # ... on one side only
    "stiffening": {"stiffening.c20_mpa": 0.15},
    "plane_strain": {"plane_strain.on": 1.0},
    "gravity": {"gravity.gx_g": 1.0, "gravity.gy_g": 0.0},        # specimen standing on its side
    "substrate_friction": {"substrate_friction.mu": 1.0},         # silicone on a table (the paper's mu)
    "camera_scale": {"camera_scale.s": 0.05},
    "camera_rotation": {"camera_rotation.angle_deg": 5.0},
    "camera_offset": {"camera_offset.dx_mm": 0.1, "camera_offset.dy_mm": -0.05},
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from puzzlebot.commands.bench import int_at_least, positive_float

    p.add_argument("--no-sweep", action="store_true", help="time the diagnose only (--repeats times)")
    p.add_argument("--workers", type=int_at_least(1), default=None, help="diagnose's processes (default: the CPUs)")
    p.add_argument("--noise-mm", type=positive_float(), default=None,
                   help="marker reading noise, one sigma, mm (default: 0.02 for the timed diagnose, 0.01 for the "
                        "sweep: a 0.6 mm dot's centroid in a 25 px/mm image is good to a few um)")
    p.add_argument("--effects", default=None, help="comma-separated subset of the sweep")
    p.add_argument("--currents", default=None,
                   help="comma-separated current levels of the sweep's files, A, in the order applied (default: "
                        "SWEEP_CURRENTS, the loop 0.1, 0.2, 0.3, 0.2, 0.1 A)")


def sweep_case(name: str, truth: dict, noise_mm: float, seed: int, currents, workers=None) -> dict:
    """Hide `truth`, diagnose, and compare: the numbers of one row of the sweep."""
    from models.calibration import Calibration
    from models.docking_calibration import DockingMarkerModel, synthesize

    data = synthesize(truth, noise_mm=noise_mm, seed=seed, currents=currents)
    t0 = time.perf_counter()
    cal = Calibration(DockingMarkerModel(data), workers=workers)
    diag = cal.diagnose()
    seconds = time.perf_counter() - t0
    names = [r["effect"] for r in diag["ranking"]]
    row = next(r for r in diag["ranking"] if r["effect"] == name)
    fitted = {k: v["value"] for k, v in row["params"].items()}
    within = {k: (abs(fitted[k] - v) <= 0.1 * abs(v) if v else abs(fitted[k]) < 1e-9)
              or row["params"][k]["ci95"][0] <= v <= row["params"][k]["ci95"][1] for k, v in truth.items()}
    log.info("%s: rank %d, fitted %s, error %.4f -> %.4f mm, %.0f s", name, names.index(name) + 1, fitted,
             diag["baseline"]["mean_error_mm"], row["error_after_mm"], seconds)
    return {"effect": name, "truth": truth, "rank": names.index(name) + 1, "verdict": diag["verdict"],
            "status": diag["status"], "indistinguishable": diag["indistinguishable"],
            "separate_by": [d["separate_by"]["measurement"] if d["separate_by"] else None for d in diag["separations"]],
            "fitted": fitted,
            "ci95": {k: v["ci95"] for k, v in row["params"].items()}, "fitted_ok": all(within.values()),
            "error_before_mm": diag["baseline"]["mean_error_mm"], "error_after_mm": row["error_after_mm"],
            "noise_floor_mm": diag["baseline"]["noise_floor_mm"], "seconds": seconds,
            "model_evaluations": diag["model_evaluations"]}


def run(args: argparse.Namespace) -> dict:
    import statistics

    import numpy as np

    from models import docking_calibration
    from models.calibration import Calibration
    from models.docking_calibration import DockingMarkerModel
    from models.errors import ParameterError, check_range
    from puzzlebot.cli import UsageError
    from puzzlebot.commands.bench import write_result

    # Every option is checked before the timed synthesize (~20 s of FEM) and diagnose (minutes): a typo must
    # not cost them first. --workers and --noise-mm are checked by their argparse types.
    names = args.effects.split(",") if args.effects else list(REALISTIC)
    unknown = [n for n in names if n not in REALISTIC]
    if unknown:
        raise UsageError(f"--effects: {unknown[0]!r} is not an effect of the sweep; valid: {', '.join(REALISTIC)}")
    try:
        currents = (tuple(float(c) for c in args.currents.split(",")) if args.currents
                    else docking_calibration.SWEEP_CURRENTS)
    except ValueError:
        raise UsageError(f"--currents {args.currents!r}: valid: comma-separated currents, A") from None
    try:
        for k, c in enumerate(currents):
            check_range(f"--currents[{k}]", c, 0.0, np.inf, hi_open=True)
    except ParameterError as exc:
        raise UsageError(f"{exc} A (--currents {args.currents})") from None
    if not currents:
        raise UsageError(f"--currents {args.currents!r}: valid: at least one current, A")

    timed_noise = TIMED_NOISE if args.noise_mm is None else args.noise_mm
    # Looked up on the module when called, so that a test can replace it.
    data = docking_calibration.synthesize(REALISTIC["beam_thickness"], noise_mm=timed_noise, seed=1)

    # Each repeat: the peer, one cold model evaluation (the baseline, both levels, in this process), then a
    # cold diagnose (a fresh engine, the solve cache emptied before each), in turns. The diagnose over the
    # evaluation is the diagnose's cost in model evaluations; against `model_evaluations` it shows what the
    # worker processes gain.
    diag_times, eval_times, diags = [], [], []
    workers = None
    for k in range(args.repeats):
        docking_calibration._solve.cache_clear()
        t0 = time.perf_counter()
        DockingMarkerModel(data).predict({})
        eval_times.append(time.perf_counter() - t0)
        docking_calibration._solve.cache_clear()
        t0 = time.perf_counter()
        cal = Calibration(DockingMarkerModel(data), workers=args.workers)
        diags.append(cal.diagnose())
        diag_times.append(time.perf_counter() - t0)
        workers = cal.workers
        log.info("cold diagnose %d/%d: %.1f s; one cold model evaluation: %.1f s", k + 1, args.repeats,
                 diag_times[-1], eval_times[-1])
    diag = diags[-1]
    cold = statistics.median(diag_times)
    evaluation = statistics.median(eval_times)
    result = {"diagnose_cold_seconds": cold, "diagnose_cold_seconds_all": diag_times, "repeats": args.repeats,
              "evaluation_cold_seconds": evaluation, "evaluation_cold_seconds_all": eval_times,
              "diagnose_over_evaluation": cold / evaluation,
              "peer": "one cold model evaluation (baseline, both levels, this process), in turns with the diagnose",
              "workers": workers, "target_seconds": 120.0,
              "markers": len(data.marker_ids),
              "levels": len(data.currents), "effects": len(diag["ranking"]),
              "model_evaluations": diag["model_evaluations"],
              # verdict None is either nothing claimed or a tie: claimed, status and the ties tell which.
              "verdict": diag["verdict"], "claimed": diag["claimed"], "status": diag["status"],
              "indistinguishable": diag["indistinguishable"],
              "same_verdict_every_repeat": len({(d["verdict"], str(d["claimed"])) for d in diags}) == 1}
    if not args.no_sweep:
        result["sweep_currents"] = list(currents)
        noise = SWEEP_NOISE if args.noise_mm is None else args.noise_mm
        result["sweep_noise_mm"] = noise
        cases = []
        for i, n in enumerate(names):
            cases.append(sweep_case(n, REALISTIC[n], noise, seed=10 + i, currents=currents, workers=args.workers))
            # The sweep takes an hour: what is done so far is on disk.
            write_result(args, {**result, "cases": cases}, partial=True)
        none = docking_calibration.synthesize({}, noise_mm=noise, seed=99, currents=currents)
        d0 = Calibration(DockingMarkerModel(none), workers=args.workers).diagnose()
        result["cases"] = cases
        result["no_effect"] = {"verdict": d0["verdict"], "claimed": d0["claimed"], "status": d0["status"]}
        result["ranked_first"] = sum(c["rank"] == 1 for c in cases)
        result["fitted_ok"] = sum(c["fitted_ok"] for c in cases)
    return result
