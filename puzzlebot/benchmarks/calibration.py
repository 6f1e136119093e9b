"""Calibration benchmark: diagnose over the whole registry on a 6-marker, 2-level file, and the hidden-effect sweep.

First a cold diagnose (empty solve cache) of a file with a hidden beam thickness offset (two levels,
0.02 mm noise): the time the issue's target (< 2 minutes on 2 cores) is about. Then, unless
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
    p.add_argument("--no-sweep", action="store_true", help="time one diagnose only")
    p.add_argument("--workers", type=int, default=None, help="diagnose's processes (default: the CPUs)")
    p.add_argument("--noise-mm", type=float, default=None,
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
    from models import docking_calibration
    from models.calibration import Calibration
    from models.docking_calibration import DockingMarkerModel, synthesize
    from puzzlebot.io import write_json_atomic

    from puzzlebot.cli import UsageError

    # The sweep's options are read before the timed diagnose: a typo must not cost its minutes first.
    names = args.effects.split(",") if args.effects else list(REALISTIC)
    unknown = [n for n in names if n not in REALISTIC]
    if unknown:
        raise UsageError(f"--effects: {unknown[0]!r} is not an effect of the sweep; valid: {', '.join(REALISTIC)}")
    try:
        currents = (tuple(float(c) for c in args.currents.split(",")) if args.currents
                    else docking_calibration.SWEEP_CURRENTS)
    except ValueError:
        raise UsageError(f"--currents {args.currents!r}: valid: comma-separated currents, A") from None
    timed_noise = TIMED_NOISE if args.noise_mm is None else args.noise_mm
    data = synthesize(REALISTIC["beam_thickness"], noise_mm=timed_noise, seed=1)
    docking_calibration._solve.cache_clear()
    t0 = time.perf_counter()
    cal = Calibration(DockingMarkerModel(data), workers=args.workers)
    diag = cal.diagnose()
    cold = time.perf_counter() - t0
    result = {"diagnose_cold_seconds": cold, "workers": cal.workers, "target_seconds": 120.0,
              "markers": len(data.marker_ids),
              "levels": len(data.currents), "effects": len(diag["ranking"]),
              "model_evaluations": diag["model_evaluations"], "verdict": diag["verdict"]}
    if not args.no_sweep:
        result["sweep_currents"] = list(currents)
        noise = SWEEP_NOISE if args.noise_mm is None else args.noise_mm
        result["sweep_noise_mm"] = noise
        cases = []
        for i, n in enumerate(names):
            cases.append(sweep_case(n, REALISTIC[n], noise, seed=10 + i, currents=currents, workers=args.workers))
            # The sweep takes an hour: what is done so far is on disk.
            write_json_atomic(args.out / "bench_calibration.json", {**result, "cases": cases, "partial": True})
        none = synthesize({}, noise_mm=noise, seed=99, currents=currents)
        d0 = Calibration(DockingMarkerModel(none), workers=args.workers).diagnose()
        result["cases"] = cases
        result["no_effect"] = {"verdict": d0["verdict"], "claimed": d0["claimed"], "status": d0["status"]}
        result["ranked_first"] = sum(c["rank"] == 1 for c in cases)
        result["fitted_ok"] = sum(c["fitted_ok"] for c in cases)
    write_json_atomic(args.out / "bench_calibration.json", result)
    return result
