"""`puzzlebot topology`: module outlines of a base solid with an MT curve, planar and spherical."""

from __future__ import annotations

import argparse

from models.curves import CONSTRUCTIONS
from models.solids import SOLIDS

HELP = "generate module outlines (planar and spherical), meshes and the Fig. 3 figure"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    p.add_argument("--solid", default="cube", help=f"base solid: {', '.join(SOLIDS)} (default cube)")
    p.add_argument("--curve", default="jigsaw", help="MT curve family: jigsaw or sinusoidal (default jigsaw)")
    p.add_argument("--edge", type=float, default=150.0, help="edge length a of the base solid, mm (default 150)")
    p.add_argument("--A", type=float, default=None, help="relative sine amplitude in [0, 1] (default 0.3)")
    p.add_argument("--C", type=float, default=None,
                   help="jigsaw lock height, fraction of a/2, in (0, 1] (default 0.14)")
    p.add_argument("--theta", type=float, default=None, help="jigsaw slant angle, degrees in (0, 90) (default 70)")
    p.add_argument("--n", type=int, default=None, help="jigsaw tabs per module per edge, >= 1 (default 2)")
    p.add_argument("--construction", choices=CONSTRUCTIONS, default=None,
                   help="jigsaw construction: consistent (default, exactly odd) or printed (Eq. 3 as printed)")
    p.add_argument("--thickness", type=float, default=5.0, help="module thickness for the meshes, mm (default 5)")
    add_output_arguments(p, default_out="runs/topology")


def compute(args: argparse.Namespace) -> dict:
    """Build the topology, write its files under args.out, return the summary."""
    from models.curves import make_curve
    from models.export import check_thickness, module_meshes, modules_record, save_meshes
    from models.figures import plot_topology
    from models.solids import make_solid
    from models.topology import build_topology, max_neighbour_gap, sphere_area_rel_error, sphere_coverage_error
    from puzzlebot.io import write_json_atomic

    names = ("A", "C", "theta", "n", "construction") if args.curve == "jigsaw" else ("A",)
    ignored = [k for k in ("C", "theta", "n", "construction") if k not in names and getattr(args, k) is not None]
    if ignored:
        from puzzlebot.cli import UsageError

        raise UsageError(f"--{ignored[0]} = {getattr(args, ignored[0])!r}: the {args.curve} curve has no jigsaw "
                         "lock; valid: --curve jigsaw, or leave out --C, --theta, --n and --construction")
    params = {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}
    solid = make_solid(args.solid, args.edge)
    check_thickness(args.thickness, solid.radius)
    curve = make_curve(args.curve, args.edge, **params)
    topo = build_topology(solid, curve)
    # Everything that can be refused is checked, and every mesh built, before the first file is written.
    meshes = module_meshes(topo, args.thickness)
    record = modules_record(topo)
    out = args.out
    files = [write_json_atomic(out / "modules.json", record),
             plot_topology(topo, out / "topology.png"),
             *save_meshes(meshes, out / "meshes")]
    limbs = sorted({m.n_limbs for m in topo.modules})
    males = [f for f in topo.modules[0].features if f.kind == "male"]
    return {
        "solid": solid.name,
        "curve": args.curve,
        "modules": len(topo.modules),
        "limbs_per_module": limbs[0] if len(limbs) == 1 else
        {str(n): sum(m.n_limbs == n for m in topo.modules) for n in limbs},
        "sphere_radius": solid.radius,
        # An orientation check only (see its docstring); the coverage error is the tiling check.
        "sphere_area_rel_error": sphere_area_rel_error(topo),
        "sphere_coverage_error": sphere_coverage_error(topo),
        "max_neighbour_gap": max_neighbour_gap(topo),
        # The planar outlines of neighbours are not complements: a male tab's excess over its planar slot
        # (models.topology.planar_tab_misfit; modules.json also names the worst tab).
        **{f"planar_tab_{k}": v for k, v in record["planar_tab_misfit"].items() if k != "worst"},
        "curve_is_odd": curve.odd,
        "male_tabs_per_edge": len(males) // max(1, topo.modules[0].n_limbs),
        "min_neck_width_mm": min((f.neck_width for m in topo.modules for f in m.features), default=None),
        "files": [str(f) for f in files],
    }


def run(args: argparse.Namespace) -> dict:
    return compute(args)
