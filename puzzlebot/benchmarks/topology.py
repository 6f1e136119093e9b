"""Topology benchmark: time to build every solid's modules and the accuracy of their tiling."""

from __future__ import annotations

import argparse

HELP = "build the modules of every solid; seconds, area error, neighbour gap"


def run(args: argparse.Namespace) -> dict:
    from models.curves import JigsawCurve
    from models.solids import SOLIDS, make_solid
    from models.topology import build_topology, max_neighbour_gap, sphere_area_rel_error
    from puzzlebot.io import write_json_atomic
    from puzzlebot.timing import median_seconds

    cases = []
    for name in SOLIDS:
        solid = make_solid(name, 150.0)
        curve = JigsawCurve(150.0)
        seconds, _, topo = median_seconds(lambda: build_topology(solid, curve), args.repeats)
        cases.append({"name": name, "modules": len(topo.modules), "seconds": seconds,
                      "points_per_module": len(topo.modules[0].planar),
                      "sphere_area_rel_error": sphere_area_rel_error(topo),
                      "max_neighbour_gap_rel": max_neighbour_gap(topo) / topo.radius})
    result = {"cases": cases}
    write_json_atomic(args.out / "bench_topology.json", result)
    return result
