"""Pull-out of a docked male tab from its female slot: 2D FEM with contact and friction.

The shared edge is module 0's planar edge `slot` 0 of the project topology
(the geometry MuJoCo's scene uses, `sim_env.scene`): a window around one
docking position is cut into the male side (the module owning the tab) and
the female side (its neighbour), each shrunk by half the clearance `gap` so
they start apart. The female side's far edge is fixed; the male side's far
edge is clamped and pulled along the pull-out direction (from the tab's free
end toward its neck). The summed reaction of the clamp along that direction,
over the pull, is the pull-out force curve; its maximum is the pull-out force.
Plane stress, incompressible Neo-Hookean Dragon Skin, IPC contact between
all boundaries with lagged friction. Units: mm, N, MPa.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
import shapely.validation
from shapely.geometry import Polygon, box

import fem
from fem.contact import BarrierContact, barrier_stiffness
from models.curves import JigsawCurve
from models.errors import ParameterError, check_range
from models.mechanism import TopologyParams
from models.solids import make_solid
from models.topology import build_topology

_NODE_TOL = 1e-3  # mm: a node this close to a line lies on it

@dataclass(frozen=True)
class PulloutParams:
    """One pull-out test."""

    topology: TopologyParams = field(default_factory=TopologyParams)
    k: int = 1
    """Docking position along the edge, 1 .. 2n."""
    gap: float = 2.4
    """Clearance between the docked outlines, mm (the MuJoCo scene's)."""
    half_width: float = 30.0
    """Half the window along the edge, mm."""
    depth: float = 32.0
    """Window reach on each side of the chord, mm."""
    pull: float = 0.7
    """Pull of the clamp, as a fraction of the lock height."""
    thickness: float = 10.0
    """Out-of-plane thickness, mm."""
    material: object = field(default_factory=fem.NeoHookean)
    mesh_size: float = 1.6
    friction: float = 1.0
    """Silicone on silicone (the paper's Abaqus model used 1.0)."""
    contact_scale: float = 1.0
    steps: int = 14

    def __post_init__(self):
        for name in ("gap", "half_width", "depth", "pull", "thickness", "mesh_size", "contact_scale"):
            check_range(name, getattr(self, name), 0.0, np.inf, lo_open=True, hi_open=True)
        check_range("friction", self.friction, 0.0, np.inf, hi_open=True)
        if not 1 <= self.k <= 2 * self.topology.n:
            raise ParameterError("k", self.k, f"[1, {2 * self.topology.n}]")


@dataclass(frozen=True, eq=False)
class Pullout:
    """The force-pull curve of one test."""

    params: PulloutParams
    pull: np.ndarray
    """(steps + 1,) clamp displacement along the pull-out direction, mm."""
    force: np.ndarray
    """(steps + 1,) clamp reaction along the pull-out direction, N."""
    energy: np.ndarray
    """(steps + 1,) the solve's total potential, N mm: strain energy plus contact barrier (plus friction's
    dissipation potential of the step), the work the clamp has done on a frictionless pull."""
    lock_height: float
    """Tab depth from neck line to free end, mm."""
    axis: np.ndarray
    converged: bool
    reason: str | None
    mesh: fem.Mesh

    @property
    def peak_force(self) -> float:
        """The pull-out force: the largest reaction over the pull, N."""
        return float(self.force.max())


def geometry(params: PulloutParams) -> dict:
    """Male and female regions of the window, the pull-out axis and the clamp lines (mm, chord along x)."""
    t = params.topology
    topo = build_topology(make_solid(t.solid, t.edge), JigsawCurve(t.edge, A=t.A, C=t.C, theta=t.theta, n=t.n))
    a = topo.modules[0]
    edge = a.edge_points(0, "planar")
    feat = next(f for f in a.features if f.slot == 0 and f.k == params.k)
    neck, bottom = feat.neck.mean(axis=0), feat.bottom.mean(axis=0)
    # The tab's frame: origin at the neck's midpoint, y from the neck toward the male's free end
    # (so the module owning the male lies at y < 0 whichever module that is).
    ey = (bottom - neck) / np.linalg.norm(bottom - neck)
    basis = np.stack([np.array([ey[1], -ey[0]]), ey])
    curve = (edge - neck) @ basis.T
    far = 10 * t.edge
    # The stretch of the edge curve through the window, closed far on the male's side.
    hw = params.half_width
    i0 = i1 = int(np.argmin(np.linalg.norm(curve, axis=1)))
    while i0 > 0 and -hw - 1 < curve[i0 - 1, 0] < hw + 1:
        i0 -= 1
    while i1 < len(curve) - 1 and -hw - 1 < curve[i1 + 1, 0] < hw + 1:
        i1 += 1
    piece = curve[i0:i1 + 1]
    if piece[0, 0] > piece[-1, 0]:
        piece = piece[::-1]
    below = Polygon(np.vstack([piece, [[piece[-1, 0], -far], [piece[0, 0], -far]]]))
    if not below.is_valid:
        raise ParameterError("half_width", params.half_width, "a window whose sides cross the edge only once",
                             why=shapely.validation.explain_validity(below))
    win = box(-hw, -params.depth, hw, params.depth)
    # Simplified: the curve is sampled every 0.5 mm and the offset leaves near-duplicate vertices.
    shrink = lambda g: _largest(g.buffer(-params.gap / 2, join_style="mitre")).simplify(0.1)  # noqa: E731
    return {"male": shrink(win.intersection(below)), "female": shrink(win.difference(below)),
            "axis": np.array([0.0, -1.0]), "lock_height": float(np.linalg.norm(bottom - neck)),
            "male_far_y": -params.depth + params.gap / 2, "female_far_y": params.depth - params.gap / 2,
            "feature": feat}


def _largest(g):
    return max(getattr(g, "geoms", [g]), key=lambda p: p.area)


def pullout(params: PulloutParams = PulloutParams()) -> Pullout:
    """Solve the pull-out test; a failed solve keeps the converged part of the curve."""
    g = geometry(params)
    mesh = fem.mesh_polygon(shapely.MultiPolygon([g["male"], g["female"]]), params.mesh_size)
    pts = mesh.points
    bnd = mesh.nodes("boundary")
    in_male = shapely.contains_xy(g["male"].buffer(_NODE_TOL), pts[:, 0], pts[:, 1])
    clamp = bnd[(np.abs(pts[bnd, 1] - g["male_far_y"]) < _NODE_TOL) & in_male[bnd]]
    fixed = bnd[(np.abs(pts[bnd, 1] - g["female_far_y"]) < _NODE_TOL) & ~in_male[bnd]]
    if len(clamp) < 2 or len(fixed) < 2:
        raise ParameterError("mesh_size", params.mesh_size, "a size that puts nodes on both clamped edges")
    model = fem.ElasticModel(mesh, params.material, thickness=params.thickness)
    dhat = 0.5 * params.mesh_size
    kappa = barrier_stiffness(params.material.mu, dhat, params.thickness, params.contact_scale)
    contact = BarrierContact.from_mesh(mesh, dhat=dhat, kappa=kappa, friction=params.friction)
    total = params.pull * g["lock_height"] * g["axis"]
    loads = [fem.Fixed(fixed), fem.Displacement(clamp, (float(total[0]), float(total[1])))]
    # Near the peak, where the tab slides out, a step may need more Newton iterations than the default 40.
    res = fem.solve(model, loads, [contact], fem.SolverOptions(steps=params.steps, max_iterations=80))
    # The clamp's reaction on the male side, along the pull: what holds the tab back.
    force = res.reactions[:, clamp, :].sum(axis=1) @ g["axis"]
    return Pullout(params=params, pull=res.times * params.pull * g["lock_height"], force=force,
                   energy=res.energies, lock_height=g["lock_height"], axis=g["axis"], converged=res.converged,
                   reason=res.reason, mesh=mesh)
