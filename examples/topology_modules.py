"""Module topology of a spherically reconfigurable robot (paper section II, Fig. 3).

Builds the modules of a base solid with the jigsaw MT curve on every edge,
checks the two truths the construction rests on (neighbours share their
boundary on the sphere; the modules tile it), and writes the planar and
spherical outlines, meshes and the Fig. 3 figure.

    python examples/topology_modules.py --solid cuboctahedron --out runs/example-topology
"""

import argparse
from pathlib import Path

from models.curves import JigsawCurve
from models.export import modules_record, write_meshes
from models.figures import plot_topology
from models.solids import SOLIDS, make_solid
from models.topology import build_topology, max_neighbour_gap, sphere_area_rel_error
from puzzlebot.io import write_json_atomic


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--solid", default="cube", choices=SOLIDS)
    p.add_argument("--edge", type=float, default=150.0, help="edge length, mm")
    p.add_argument("--out", type=Path, default=Path("runs/example-topology"))
    p.add_argument("--smoke", action="store_true", help="coarse sampling, for the test suite")
    args = p.parse_args(argv)
    curve = JigsawCurve(args.edge, ds=args.edge / 100 if args.smoke else 0.0)
    topo = build_topology(make_solid(args.solid, args.edge), curve)
    gap, area = max_neighbour_gap(topo), sphere_area_rel_error(topo)
    print(f"{args.solid}: {len(topo.modules)} modules, R = {topo.radius:.2f} mm, "
          f"largest neighbour gap {gap:.2e} mm, area error {area:.1e}")
    write_json_atomic(args.out / "modules.json", modules_record(topo))
    plot_topology(topo, args.out / "topology.png")
    if not args.smoke:
        write_meshes(topo, args.out / "meshes", thickness=5.0)
    assert gap < 1e-9 * topo.radius and area < 1e-6
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
