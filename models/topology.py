"""Module topology: edge curves projected onto the circumscribed sphere and onto each module's plane.

The chain of paper section II (NOTES.md section 1): the MT curve is sketched
in each edge's frame, projected orthographically along the edge's midpoint
direction onto the circumscribed sphere (the spherical configuration), and
from there by the azimuthal equidistant projection centred at the face centre
onto the module's plane (the planar configuration). One module per face, one
limb per face edge.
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

    With `check`, every planar outline must be a simple polygon and every tab
    must have a positive neck; otherwise a ParameterError says which module failed.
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
        if check:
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
    for feat in module.features:
        if feat.neck_width <= 0:
            raise ParameterError("curve parameters", params, "values giving every tab a positive neck",
                                 why=f"module {module.index}, edge {feat.slot}, position {feat.k}")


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
    """|sum of module areas on the sphere - 4 pi R^2| / (4 pi R^2)."""
    total = sum(spherical_area(m.spherical, m.chart.f, topo.radius) for m in topo.modules)
    full = 4 * np.pi * topo.radius**2
    return abs(total - full) / full
