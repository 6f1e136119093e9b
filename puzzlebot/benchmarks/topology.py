"""Topology benchmark: time to build every solid's modules and the accuracy of their tiling.

The peer, timed in turns with the jigsaw build on the same solid: the sinusoidal edge curve
(`SinusoidalCurve`, no interlocks) sampled at as many points per edge as the jigsaw's polyline, so
that `jigsaw_over_sine` is what the jigsaw's tabs (lock sites, outline checks) cost over a plain
curve of the same resolution, not a difference in point count.
"""

from __future__ import annotations

import argparse
import logging

HELP = ("build the modules of every solid; seconds, area and coverage errors, neighbour gap; "
        "against the sine curve in turns")

log = logging.getLogger("puzzlebot")


def run(args: argparse.Namespace) -> dict:
    import statistics

    from models.curves import JigsawCurve, SinusoidalCurve
    from models.solids import SOLIDS, make_solid
    from models.topology import build_topology, max_neighbour_gap, sphere_area_rel_error, sphere_coverage_error
    from puzzlebot.timing import interleaved_medians

    cases = []
    jigsaw = JigsawCurve(150.0)
    samples = len(jigsaw.polyline())
    sine = SinusoidalCurve(150.0, samples=samples if samples % 2 else samples + 1)
    for name in SOLIDS:
        solid = make_solid(name, 150.0)
        built = {}

        def jig():
            built["topo"] = build_topology(solid, jigsaw)  # the last build gives the accuracy numbers

        times = interleaved_medians({"jigsaw": jig, "sine": lambda: build_topology(solid, sine)},
                                    args.repeats, warmup=1)
        topo = built["topo"]
        case = {"name": name, "modules": len(topo.modules), "seconds": times["jigsaw"],
                "sine_seconds": times["sine"], "jigsaw_over_sine": times["jigsaw"] / times["sine"],
                "repeats": args.repeats, "warmup": 1,
                "points_per_module": len(topo.modules[0].planar),
                "sphere_area_rel_error": sphere_area_rel_error(topo),  # orientation only; coverage is the tiling
                "sphere_coverage_error": sphere_coverage_error(topo),
                "max_neighbour_gap_rel": max_neighbour_gap(topo) / topo.radius}
        cases.append(case)
        log.info("%s: %d modules, %.4f s (sine %.4f s, ratio %.2f), area error %.2e, gap %.2e", name,
                 case["modules"], case["seconds"], case["sine_seconds"], case["jigsaw_over_sine"],
                 case["sphere_area_rel_error"], case["max_neighbour_gap_rel"])
    return {"cases": cases, "peer": f"SinusoidalCurve(150, samples={sine.samples}) on the same solid, in turns",
            "sine_samples": sine.samples,
            "jigsaw_over_sine_median": statistics.median(c["jigsaw_over_sine"] for c in cases),
            "total_seconds": sum(c["seconds"] for c in cases)}
