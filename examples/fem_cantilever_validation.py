"""FEM validation: a slender cantilever against Timoshenko beam theory, linear and quadratic triangles.

Problem: a 20 x 1 mm strip of Dragon Skin 10 (incompressible Neo-Hookean, plane
stress, E = 3 mu), clamped at x = 0, a small shear traction on its free end
(the linear range). Reference: Timoshenko's tip deflection
P L^3 / (3 E I) + P L / (k G A), k = 5/6. The docking lattice deforms by
bending of beams of this slenderness, which is why the docking model uses
quadratic triangles: linear ones lock in bending (they reach about 65 % of
the reference with two elements across), quadratic ones are 1.15 % off with
one and under 0.5 % with two or more. The run prints and plots deflection /
reference against elements across, and checks that every quadratic mesh is
within TOLERANCE (1.5 %) of the reference.

    python3 examples/fem_cantilever_validation.py --out runs/example-cantilever [--smoke]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fem import EdgeTraction, ElasticModel, Fixed, NeoHookean, SolverOptions, rectangle_mesh, solve

LENGTH, HEIGHT = 20.0, 1.0  # mm
TOLERANCE = 0.015  # of the reference; quadratic triangles, one element across: 0.9885


def tip_ratio(across: int, order: int) -> tuple[float, int]:
    """Tip deflection over Timoshenko's and the DOF count, for `across` elements through the height."""
    mesh = rectangle_mesh(LENGTH, HEIGHT, 20 * across, across)
    mesh = mesh if order == 1 else mesh.quadratic()
    mat = NeoHookean()
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, LENGTH))
    e, i = 3 * mat.mu, HEIGHT**3 / 12
    load = 1e-6 * e * i / LENGTH**2  # N per mm of thickness: deflection ~ 3e-7 L, the linear range
    res = solve(ElasticModel(mesh, mat, 1.0), [Fixed(left), EdgeTraction(right, (0.0, load / HEIGHT))],
                options=SolverOptions(steps=1))
    if not res.converged:
        raise RuntimeError(f"cantilever with {across} elements across (order {order}) failed: {res.reason}")
    ref = load * LENGTH**3 / (3 * e * i) + load * LENGTH / (5 / 6 * mat.mu * HEIGHT)
    return float(res.displacement[right, 1].mean() / ref), 2 * mesh.n_nodes


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/example-cantilever"))
    p.add_argument("--smoke", action="store_true", help="fewer meshes, for the test suite")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    across = (1, 2) if args.smoke else (1, 2, 4, 8)
    rows = []
    for order in (1, 2):
        for n in across:
            ratio, dofs = tip_ratio(n, order)
            rows.append({"order": order, "across": n, "dofs": dofs, "tip_over_timoshenko": ratio})
            print(f"order {order}, {n} across ({dofs} DOF): tip / Timoshenko = {ratio:.4f}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for order, style in ((1, "o-"), (2, "s-")):
        r = [x for x in rows if x["order"] == order]
        ax.plot([x["across"] for x in r], [x["tip_over_timoshenko"] for x in r], style,
                label=("linear" if order == 1 else "quadratic") + " triangles")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xscale("log", base=2)
    ax.set_xlabel("elements through the height")
    ax.set_ylabel("tip deflection / Timoshenko")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "cantilever.png", dpi=110)
    (args.out / "cantilever.json").write_text(json.dumps(rows, indent=1))
    quadratic = [x["tip_over_timoshenko"] for x in rows if x["order"] == 2]
    if not all(abs(r - 1.0) < TOLERANCE for r in quadratic):
        raise SystemExit(f"quadratic triangles off Timoshenko by more than {TOLERANCE:.1%}: {quadratic}")


if __name__ == "__main__":
    main()
