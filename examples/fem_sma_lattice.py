"""A 3 x 5 re-entrant honeycomb tab pulled by two SMA wires: the `fem` API end to end.

Problem (paper section III-B, NOTES section 3, a sketch of the docking mechanism):
the lattice (H = 15 mm, L = 25 mm, beams 0.95 mm, bow-tie cells with apexes
pushed in by h / 4) sits on a fixed base; a rigid shell on top; two wires, one
per row of side patches, pull the left and right sides together with a
smooth-step ramp. Dragon Skin 10, incompressible Neo-Hookean, plane stress,
5 mm out of plane. No reference value: the run checks that the solve
converges, that each wire draws its two side patches together, and that the
four patches and the shell stay rigid (each moves as one body: its nodes'
displacements differ by less than RIGID_TOL). Self-contact is left out here,
so the wire force stays below the point where beams touch.

    python3 examples/fem_sma_lattice.py --out runs/fem-sma-lattice [--smoke]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, box

from fem import ElasticModel, Fixed, NeoHookean, RigidPatch, SMAWire, SolverOptions, mesh_polygon, solve
from fem.io import plot_deformed, write_result

RIGID_TOL = 1e-9  # mm: the spread of a rigid part's node displacements (they are one unknown, up to rounding)


def lattice(heights=(5.0, 5.0, 5.0), widths=(5.0,) * 5, beam=0.95, kappa=0.25):
    """The lattice outline: bow-tie cells' centre-lines thickened by beam / 2 on each side."""
    lines = []
    y0 = 0.0
    for h in heights:
        x0 = 0.0
        for w in widths:
            a = kappa * h
            lines += [LineString([(x0, y0), (x0 + w, y0)]), LineString([(x0, y0 + h), (x0 + w, y0 + h)]),
                      LineString([(x0, y0), (x0 + a, y0 + h / 2), (x0, y0 + h)]),
                      LineString([(x0 + w, y0), (x0 + w - a, y0 + h / 2), (x0 + w, y0 + h)])]
            x0 += w
        y0 += h
    body = shapely.union_all([ln.buffer(beam / 2, cap_style="square", join_style="mitre") for ln in lines])
    return body.intersection(box(-beam / 2, -beam / 2, sum(widths) + beam / 2, sum(heights) + beam / 2))


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/fem-sma-lattice"))
    parser.add_argument("--force", type=float, default=0.05, help="wire tension at the end of the ramp, N")
    parser.add_argument("--smoke", action="store_true", help="coarse mesh and few steps (for the test)")
    args = parser.parse_args(argv)

    beam, length, height = 0.95, 25.0, 15.0
    shell = box(-beam / 2, height - beam / 2, length + beam / 2, height + 2.0)
    body = lattice(beam=beam).union(shell)
    # Side patches on the apexes of the outer chevrons of rows 1 and 2 (pushed in by h / 4), where the wires attach.
    apex = 0.25 * 5.0
    patches = {f"{side}{row}": box(xc - beam / 2, y - 0.6, xc + beam / 2, y + 0.6)
               for row, y in ((1, 7.5), (2, 12.5)) for side, xc in (("left", apex), ("right", length - apex))}
    regions = {"shell": shell, "base": LineString([(-beam / 2, -beam / 2), (length + beam / 2, -beam / 2)]),
               **patches}
    mesh = mesh_polygon(body, size=0.6 if args.smoke else 0.3, regions=regions)

    model = ElasticModel(mesh, NeoHookean(), thickness=5.0)
    loads = [Fixed(mesh.nodes("base")), RigidPatch(mesh.nodes("shell"))]
    loads += [SMAWire(mesh.nodes(f"left{row}"), mesh.nodes(f"right{row}"), args.force) for row in (1, 2)]
    res = solve(model, loads, options=SolverOptions(steps=4 if args.smoke else 10))

    files = [plot_deformed(args.out / "deformed.png", mesh, res.displacement, title="SMA wires on the lattice")]
    files += write_result(args.out / "vtu", res)
    u = res.displacement
    # How much closer each wire drew its patches, and how far each rigid part's nodes moved apart, mm.
    contraction = {row: u[mesh.nodes(f"left{row}")][:, 0].mean() - u[mesh.nodes(f"right{row}")][:, 0].mean()
                   for row in (1, 2)}
    spread = {name: float(np.ptp(u[mesh.nodes(name)], axis=0).max()) for name in ("shell", *patches)}
    summary = {**res.summary(), "dofs": 2 * mesh.n_nodes,
               **{f"row{row}_contraction_mm": c for row, c in contraction.items()},
               "shell_rigid": spread["shell"] < RIGID_TOL, "rigid_spread_mm": spread, "files": [str(f) for f in files]}
    for key, value in summary.items():
        if not isinstance(value, list):
            print(f"{key}: {value}")
    if not res.converged:
        raise SystemExit(f"the solve failed: {res.reason} at t = {res.failed_time}")
    if not all(c > 0 for c in contraction.values()):
        raise SystemExit(f"a wire did not contract the tab: side patches drawn together by {contraction} mm")
    if not all(s < RIGID_TOL for s in spread.values()):
        raise SystemExit(f"a rigid part deformed: its node displacements spread by {spread} mm, "
                         f"valid: below {RIGID_TOL} mm")
    return summary


if __name__ == "__main__":
    main()
