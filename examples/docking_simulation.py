"""The docking mechanism under SMA actuation (paper section III, Fig. 4 and Fig. 7).

Solves the uniform design (all cells 5 mm, X0 = A^+ b) at both docking
positions, prints the objective of Eq. 4 and the clearances of Eq. 6 for the
two docks of a shared edge (the paper reports 1.3 mm and 4.9 mm for its
optimized designs), and writes a Fig. 7-like picture per position.

    python examples/docking_simulation.py --out runs/example-docking
"""

import argparse
from pathlib import Path

import numpy as np

from models.docking import DockingParams, coarse, pair_clearances, simulate
from models.figures import plot_mechanism
from models.lattice import Design


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--design", default="5,5,5:5,5,5,5,5", help="h1,h2,h3:w1,...,w5 in mm")
    p.add_argument("--current", type=float, default=0.5, help="SMA supply current, A")
    p.add_argument("--out", type=Path, default=Path("runs/example-docking"))
    p.add_argument("--smoke", action="store_true", help="coarse mesh, for the test suite")
    args = p.parse_args(argv)
    params = DockingParams(current=args.current)
    if args.smoke:
        params = coarse(params)
    design = Design.parse(args.design)
    sims = {}
    for position in ("upper", "lower"):
        sim = sims[position] = simulate(design, position, params)
        status = "converged" if sim.result.converged else f"failed ({sim.result.reason})"
        print(f"{position}: {status}, objective {sim.objective:.3f} mm^2, max width {sim.max_width:.2f} mm "
              f"(undeformed {np.ptp(sim.mechanism.tab.outline[:, 0]):.2f}), {2 * sim.mesh.n_nodes} DOF, "
              f"{sim.seconds['total']:.1f} s")
        plot_mechanism(sim, args.out / f"mechanism_{position}.png")
    for dock, value in pair_clearances(sims["upper"], sims["lower"]).items():
        print(f"clearance {dock}: {value:.2f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
