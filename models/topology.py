"""Module topology: edge curves projected onto the circumscribed sphere and onto each module's plane.

The chain of paper section II (NOTES.md section 1): the MT curve is sketched
in each edge's frame, projected orthographically along the edge's midpoint
direction onto the circumscribed sphere (the spherical configuration), and
from there by the azimuthal equidistant projection centred at the face centre
onto the module's plane (the planar configuration). One module per face, one
limb per face edge.

The planar outlines of two neighbours are not complements. Each module is
flattened by its own chart, centred at its own face centre, so a shared edge
is distorted differently in the two planes: on the sphere a male tab is exactly
its neighbour's female slot, in the planes it is not (on the cube at the
default parameters the male tab's bottom is about 2 mm wider than the slot's,
and the planar vertex-to-vertex chord is 175.5 mm for a = 150, as the chart
does not keep lengths). `planar_tab_misfit` measures this; the simulator
(sim_env/scene.py) reuses one module's planar edge for both sides instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.spatial import cKDTree
from shapely.geometry import Polygon
from shapely.validation import explain_validity

from models import portable as pf
from models.curves import JigsawCurve, LockSite, SinusoidalCurve
from models.errors import ParameterError
from models.solids import Solid

_TOL = 1e-12  # relative round-off allowance in projections
_AREA_TOL = 1e-6  # relative area of a tab allowed on the wrong side of its module's outline
CONFIGS = ("spherical", "planar")


@dataclass(frozen=True)
class EdgeFrame:
    """Sketch frame of one edge as seen from one face (3-vectors, mm and unit)."""

    midpoint: np.ndarray
    e: np.ndarray
    """Unit vector along the edge, from the face's vertex k to vertex k + 1 (x axis)."""
    s: np.ndarray
    """Unit vector in the plane normal to m, toward the face centre (y axis)."""
    m: np.ndarray
    """Unit vector from the solid's centre to the edge midpoint."""


def edge_frame(solid: Solid, face: int, slot: int) -> EdgeFrame:
    """The sketch frame of edge `slot` (from vertex slot to slot + 1) of face `face`."""
    idx = solid.faces[face]
    p, q = solid.vertices[idx[slot]], solid.vertices[idx[(slot + 1) % len(idx)]]
    mid = (p + q) / 2
    m = pf.unit(mid)
    e = pf.unit(q - p)
    to_centre = solid.face_centre(face) - mid
    s = to_centre - pf.dot(to_centre, m) * m - pf.dot(to_centre, e) * e
    return EdgeFrame(midpoint=mid, e=e, s=pf.unit(s), m=m)


def to_sphere(frame: EdgeFrame, xy: np.ndarray, radius: float) -> np.ndarray:
    """Orthographic projection along m: P(x, y) = x e + y s + sqrt(R^2 - x^2 - y^2) m."""
    xy = np.asarray(xy, dtype=float)
    h2 = radius**2 - (xy**2).sum(axis=1)
    if np.any(h2 <= 0):
        worst = float(np.sqrt((xy**2).sum(axis=1).max()))
        raise ParameterError("curve extent", worst, f"[0, R) with R = {radius:.6g} mm",
                             why="a point of the edge curve lies outside the circumscribed sphere's disc: "
                                 "lower the curve's amplitude A or lock height C for this solid")
    return xy[:, :1] * frame.e + xy[:, 1:] * frame.s + np.sqrt(h2)[:, None] * frame.m


@dataclass(frozen=True)
class PlaneChart:
    """The azimuthal equidistant projection centred at a face centre direction f."""

    f: np.ndarray
    """Unit vector to the face centre."""
    u1: np.ndarray
    """Unit tangent at f: the planar x axis."""
    u2: np.ndarray
    """f x u1: the planar y axis (so outlines counter-clockwise from outside stay counter-clockwise)."""
    radius: float

    def forward(self, p: np.ndarray) -> np.ndarray:
        """Sphere points (N, 3) -> plane (N, 2): r = R acos(P.f / R) along the tangent direction of P."""
        p = np.asarray(p, dtype=float)
        cosang = np.clip(pf.dot(p, self.f) / pf.norm(p), -1.0, 1.0)
        r = self.radius * pf.arccos(cosang)
        t = p - np.outer(pf.dot(p, self.f), self.f)
        tn = pf.norm(t)
        safe = np.where(tn > _TOL * self.radius, tn, 1.0)
        return np.column_stack([pf.dot(t, self.u1), pf.dot(t, self.u2)]) * (r / safe)[:, None]

    def inverse(self, q: np.ndarray) -> np.ndarray:
        """Plane (N, 2) -> sphere points (N, 3) of radius R."""
        q = np.asarray(q, dtype=float)
        r = pf.norm(q)
        safe = np.where(r > 0, r, 1.0)
        d = (q[:, :1] * self.u1 + q[:, 1:] * self.u2) / safe[:, None]
        ang = r / self.radius
        return self.radius * (np.cos(ang)[:, None] * self.f + np.sin(ang)[:, None] * d)


def face_chart(solid: Solid, face: int) -> PlaneChart:
    """The planar chart of a face: centred at its centre, x axis toward its first vertex."""
    f = solid.face_centre(face)
    f = pf.unit(f)
    v0 = solid.vertices[solid.faces[face][0]]
    u1 = pf.unit(v0 - pf.dot(v0, f) * f)
    return PlaneChart(f=f, u1=u1, u2=np.cross(f, u1), radius=solid.radius)


@dataclass(frozen=True)
class DockFeature:
    """A male tab or female slot of a module, on one of its limbs (edges)."""

    slot: int
    """The module's edge (limb) it sits on."""
    k: int
    """Docking position along the edge, 1 .. 2n from the edge's first vertex."""
    kind: str
    """'male' (a tab of this module) or 'female' (a slot receiving the neighbour's tab)."""
    row: str
    """'outer' or 'inner'."""
    side: str
    """'upper' or 'lower'; an upper male docks into the neighbour's lower female."""
    outline: np.ndarray
    """Closed outline of the tab region in the module's plane (N, 2), mm, neck line last."""
    neck: np.ndarray
    """The two neck corners in the plane (2, 2), mm."""
    bottom: np.ndarray
    """The two bottom corners in the plane (2, 2), mm."""

    @property
    def neck_width(self) -> float:
        return pf.norm(self.neck[1] - self.neck[0])

    @property
    def bottom_width(self) -> float:
        return pf.norm(self.bottom[1] - self.bottom[0])


@dataclass(frozen=True)
class Module:
    """One module (one face of the base solid) in both configurations."""

    index: int
    n_limbs: int
    spherical: np.ndarray
    """Closed outline on the sphere (N, 3), mm, first point not repeated."""
    planar: np.ndarray
    """The same outline in the module's plane (N, 2), mm, counter-clockwise."""
    edge_start: tuple[int, ...]
    """Index in the outline where each edge's curve starts (at the face's vertex slot)."""
    neighbours: tuple[tuple[int, int], ...]
    """For each edge slot: (neighbour module, the neighbour's slot of the same edge)."""
    features: tuple[DockFeature, ...]
    chart: PlaneChart

    def edge_points(self, slot: int, config: str = "spherical") -> np.ndarray:
        """The curve of edge `slot`, vertex to vertex, in the 'spherical' or 'planar' outline."""
        if config not in CONFIGS:
            raise ParameterError("config", config, " or ".join(repr(c) for c in CONFIGS))
        pts = self.spherical if config == "spherical" else self.planar
        start = self.edge_start[slot]
        stop = self.edge_start[slot + 1] if slot + 1 < self.n_limbs else len(pts)
        return np.vstack([pts[start:stop], pts[stop % len(pts)][None]])

    @property
    def polygon(self) -> Polygon:
        return Polygon(self.planar)


@dataclass(frozen=True)
class Topology:
    """All modules of a base solid with one MT curve on every edge."""

    solid: Solid
    curve: JigsawCurve | SinusoidalCurve
    modules: tuple[Module, ...]

    @property
    def radius(self) -> float:
        return self.solid.radius


def _features(curve, sites: tuple[LockSite, ...], slot: int, planar_edge: np.ndarray) -> list[DockFeature]:
    out = []
    for site in sites:
        i0, i1 = site.neck
        ring = planar_edge[i0:i1 + 1]
        out.append(DockFeature(
            slot=slot, k=site.k, kind="male" if site.owner == "self" else "female",
            row=site.row, side=site.side, outline=ring,
            neck=planar_edge[list(site.neck)], bottom=planar_edge[list(site.bottom)]))
    return out


def build_topology(solid: Solid, curve: JigsawCurve | SinusoidalCurve, *, check: bool = True) -> Topology:
    """Project `curve` onto every edge of `solid` and assemble one module per face.

    With `check`, every planar outline must be a simple polygon, every tab
    must have a positive neck, every male tab must lie inside its module and
    every female slot outside it (to a relative area of 1e-6); otherwise a
    ParameterError says which module failed. One module of each kind is
    checked: the modules of one kind are congruent.
    """
    if abs(curve.edge - solid.edge) > _TOL * solid.edge:
        raise ParameterError("curve.edge", curve.edge, f"equal to the solid's edge {solid.edge}")
    xy = curve.polyline()
    sites = curve.sites()
    R = solid.radius
    neighbours = solid.neighbours()
    modules = []
    for f, face in enumerate(solid.faces):
        chart = face_chart(solid, f)
        sph, starts, feats = [], [], []
        for slot in range(len(face)):
            edge3 = to_sphere(edge_frame(solid, f, slot), xy, R)
            starts.append(sum(len(p) for p in sph))
            sph.append(edge3[:-1])  # the last point starts the next edge
            feats += _features(curve, sites, slot, chart.forward(edge3))
        spherical = np.vstack(sph)
        module = Module(index=f, n_limbs=len(face), spherical=spherical, planar=chart.forward(spherical),
                        edge_start=tuple(starts), neighbours=tuple(neighbours[(f, k)] for k in range(len(face))),
                        features=tuple(feats), chart=chart)
        if check and all(m.n_limbs != module.n_limbs for m in modules):
            # The solids' rotations carry any face to any other of its kind, so the modules of one kind are
            # congruent in their charts: checking the first of each kind checks them all.
            _check_module(module, curve)
        modules.append(module)
    return Topology(solid=solid, curve=curve, modules=tuple(modules))


def _check_module(module: Module, curve) -> None:
    params = {k: getattr(curve, k) for k in ("A", "C", "theta", "n") if hasattr(curve, k)}
    if not shapely.LinearRing(module.planar).is_simple:
        raise ParameterError(
            "curve parameters", params, "values whose module outline is a simple polygon",
            why=f"module {module.index}'s planar outline intersects itself "
                f"({explain_validity(module.polygon)}); lower C or A, or raise n")
    body = module.polygon
    for feat in module.features:
        where = f"module {module.index}, edge {feat.slot}, position {feat.k}"
        if feat.neck_width <= 0:
            raise ParameterError("curve parameters", params, "values giving every tab a positive neck",
                                 why=where)
        tab = Polygon(feat.outline)
        if not tab.is_valid:
            raise ParameterError(
                "curve parameters", params, "values whose tabs are simple polygons closed by their neck",
                why=f"{where}: the {feat.kind} tab's neck line crosses its outline "
                    f"({explain_validity(tab)}); lower C or A, or raise theta or n")
        wrong = tab.difference(body).area if feat.kind == "male" else tab.intersection(body).area
        if wrong > _AREA_TOL * tab.area:
            place = "outside its module" if feat.kind == "male" else "inside the module"
            raise ParameterError(
                "curve parameters", params,
                "values whose male tabs lie inside their module and female slots outside it",
                why=f"{where}: {wrong:.3g} of the {feat.kind} tab's {tab.area:.4g} mm^2 lies {place} "
                    "(the next edge's curve cuts its neck); lower C or A, or raise n")


def spherical_area(points: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Area (mm^2) of the geodesic polygon through `points` on the sphere, fanned from `centre`.

    Signed solid angles of the fan triangles (Van Oosterom and Strackee), so
    a boundary that doubles back is counted correctly.
    """
    a = pf.unit(centre)
    b = pf.unit(points)
    c = np.roll(b, -1, axis=0)
    num = pf.dot(a, np.cross(b, c))
    den = 1.0 + pf.dot(b, a) + pf.dot(c, a) + pf.dot(b, c)
    return float(2.0 * pf.arctan2(num, den).sum() * radius**2)


def point_polyline_distance(points: np.ndarray, polyline: np.ndarray, k: int = 8) -> np.ndarray:
    """Distance from each point (N, d) to the polyline (M, d).

    Exact on the segments next to the `k` polyline vertices nearest each point,
    which for a densely sampled curve are the segments that matter.
    """
    k = min(k, len(polyline))
    _, near = cKDTree(polyline).query(points, k=k)
    seg = np.clip(np.concatenate([near - 1, near], axis=1), 0, len(polyline) - 2)
    p0, p1 = polyline[seg], polyline[seg + 1]
    d = p1 - p0
    dd = np.maximum((d * d).sum(axis=2), np.finfo(float).tiny)
    t = np.clip(((points[:, None, :] - p0) * d).sum(axis=2) / dd, 0.0, 1.0)
    return np.sqrt((((p0 + t[..., None] * d) - points[:, None, :]) ** 2).sum(axis=2).min(axis=1))


def max_neighbour_gap(topo: Topology) -> float:
    """Largest distance (mm) from a point of a module's spherical edge to its neighbour's matching edge."""
    gap = 0.0
    for mod in topo.modules:
        for slot, (nb, nb_slot) in enumerate(mod.neighbours):
            if nb < mod.index:
                continue
            mine = mod.edge_points(slot)
            theirs = topo.modules[nb].edge_points(nb_slot)
            gap = max(gap, point_polyline_distance(mine, theirs).max(),
                      point_polyline_distance(theirs, mine).max())
    return float(gap)


def sphere_area_rel_error(topo: Topology) -> float:
    """|sum of module areas on the sphere - 4 pi R^2| / (4 pi R^2): an orientation check only.

    The signed areas of a closed, consistently oriented decomposition sum to
    4 pi R^2 whatever the module shapes, so this stays at round-off even when
    modules intersect themselves or overlap; it detects only a broken shared
    boundary (which `max_neighbour_gap` measures directly) or a module wound the
    wrong way. It is not a coverage check: `sphere_coverage_error` is.
    """
    total = sum(spherical_area(m.spherical, m.chart.f, topo.radius) for m in topo.modules)
    full = 4 * np.pi * topo.radius**2
    return abs(total - full) / full


def rigid_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """2D rotation R and translation t minimising |src R^T + t - dst| point by point (Kabsch)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, d]) @ u.T
    return r, cd - cs @ r.T


def planar_tab_misfit(topo: Topology) -> dict:
    """How far each male tab's planar outline is from fitting its neighbour's planar female slot.

    The two outlines are the same points on the sphere (one per module chart,
    see the module docstring), so they would dock only if the charts agreed.
    Over every male tab of every module, against the mating slot of the
    neighbour across the same edge:

    - `bottom_width_excess_mm`: the largest male bottom width minus the slot's
      bottom width (positive: the tab's wide end is wider than the slot's);
    - `neck_width_excess_mm`: the same for the neck widths;
    - `penetration_mm`: the largest distance by which a point of the male
      outline lies outside the slot after the rigid motion that best fits the
      male outline onto the slot outline, point by point (Kabsch);
    - `worst`: the module, edge and position of the tab with the largest
      penetration.

    The widths' excesses may be negative (a tab narrower than its slot). All
    are 0, and `worst` None, for a curve without tabs.
    """
    bottom, neck, pen, worst = -np.inf, -np.inf, -np.inf, None
    for m in topo.modules:
        for f in (f for f in m.features if f.kind == "male"):
            nb, nb_slot = m.neighbours[f.slot]
            k = 2 * topo.curve.n + 1 - f.k
            (g,) = [g for g in topo.modules[nb].features if g.slot == nb_slot and g.k == k]
            r, t = rigid_fit(f.outline, g.outline[::-1])  # the same sphere points, in the male's order
            fitted = f.outline @ r.T + t
            slot = Polygon(g.outline)
            out = ~shapely.contains_xy(slot, fitted[:, 0], fitted[:, 1])
            depth = float(shapely.distance(slot.exterior, shapely.points(fitted[out])).max()) if out.any() else 0.0
            if depth > pen:
                pen, worst = depth, {"module": m.index, "edge": f.slot, "position": f.k}
            bottom = max(bottom, f.bottom_width - g.bottom_width)
            neck = max(neck, f.neck_width - g.neck_width)
    if worst is None:
        return {"bottom_width_excess_mm": 0.0, "neck_width_excess_mm": 0.0, "penetration_mm": 0.0, "worst": None}
    return {"bottom_width_excess_mm": float(bottom), "neck_width_excess_mm": float(neck),
            "penetration_mm": float(pen), "worst": worst}


def sphere_coverage_error(topo: Topology, samples: int = 2000, seed: int = 0) -> float:
    """Fraction of random points on the sphere, clear of every module outline, not in exactly one module.

    0 when the spherical modules tile the sphere without overlap or hole. Each
    point is tested in the plane of every module whose centre is within about
    154 degrees of it (the chart is singular only at the antipode); points
    within 1e-3 R of an outline are left out, as a sampled outline decides them
    by round-off.
    """
    R = topo.radius
    pts = np.random.default_rng(seed).normal(size=(samples, 3))
    pts = R * pts / pf.norm(pts)[:, None]
    clear = np.ones(samples, bool)
    counts = np.zeros(samples, int)
    for m in topo.modules:
        ring = np.vstack([m.spherical, m.spherical[:1]])
        clear &= point_polyline_distance(pts, ring) > 1e-3 * R
        near = pf.dot(pts, m.chart.f) > -0.9 * R
        q = m.chart.forward(pts[near])
        counts[np.flatnonzero(near)] += shapely.contains_xy(m.polygon, q[:, 0], q[:, 1])
    if not clear.any():
        return 1.0
    return float(np.mean(counts[clear] != 1))
