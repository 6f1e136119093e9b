"""Triangle meshes of planar bodies: quality meshing of polygons with holes, node and element sets.

Lengths are in mm. A `Mesh` is immutable and validated on construction: every
triangle is counter-clockwise with a positive area, so a kernel can trust it.
Elements are linear (3 nodes) or quadratic (6 nodes: the corners, then the
mid-side nodes of edges 0-1, 1-2, 2-0; VTK's and Abaqus' CPS6 order), with
straight sides. `Mesh.quadratic` turns a linear mesh into a quadratic one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
import shapely
import shapely.validation
import triangle as _triangle
from shapely.geometry import LinearRing, LineString, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

# Relative to the squared mean edge length: a triangle this flat (or flatter)
# is degenerate; relative to the bounding-box size: points this close coincide.
_TOLERANCE = 1e-10
_REFINE_PASSES = 8  # refinements towards a size field: each one meets it at the last centroids


class MeshError(ValueError):
    """A mesh or a geometry that cannot be meshed; the message names the input."""


@dataclass(frozen=True, eq=False)
class Mesh:
    """A 2D triangle mesh with named node and element sets.

    points: (n, 2) float64 node coordinates, mm.
    triangles: (m, 3) int32 node indices, counter-clockwise; or (m, 6) for
        quadratic elements (corners counter-clockwise, then the mid-side nodes
        of edges 0-1, 1-2, 2-0).
    boundary_edges: (k, 2) int32 node indices of the edges used by one
        triangle only, oriented so that the body lies on the left; for
        quadratic elements each side is two segments through its mid node
        (edge loads see the boundary as a polyline through all nodes; contact
        uses the corner chords, `boundary_sides`).
    node_sets: name -> sorted int32 node indices ("boundary" always present).
    element_sets: name -> sorted int32 triangle indices.
    """

    points: np.ndarray
    triangles: np.ndarray
    boundary_edges: np.ndarray = None
    node_sets: Mapping[str, np.ndarray] = field(default_factory=dict)
    element_sets: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        pts = np.ascontiguousarray(self.points, dtype=np.float64)
        tri = np.asarray(self.triangles)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise MeshError(f"points has shape {pts.shape}; expected (n >= 3, 2)")
        if not np.all(np.isfinite(pts)):
            raise MeshError("points contains non-finite coordinates; all must be finite")
        if tri.ndim != 2 or tri.shape[1] not in (3, 6) or len(tri) < 1:
            raise MeshError(f"triangles has shape {tri.shape}; expected (m >= 1, 3) or (m >= 1, 6)")
        if not np.issubdtype(tri.dtype, np.integer):
            raise MeshError(f"triangles has dtype {tri.dtype}; expected integers")
        if tri.min() < 0 or tri.max() >= len(pts):
            raise MeshError(f"triangles refers to node {tri.min() if tri.min() < 0 else tri.max()}; "
                            f"valid node indices are [0, {len(pts) - 1}]")
        tri = np.ascontiguousarray(tri, dtype=np.int32)
        area = signed_areas(pts, tri)
        e = pts[tri[:, [1, 2, 0]]] - pts[tri[:, :3]]
        scale = np.mean(np.sum(e * e, axis=2), axis=1)
        bad = np.abs(area) <= _TOLERANCE * scale
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise MeshError(f"triangle {k} (nodes {tri[k].tolist()}) is degenerate: area {area[k]:.3g} mm^2; "
                            f"valid range is area > {_TOLERANCE * scale[k]:.3g} mm^2 (counter-clockwise)")
        if tri.shape[1] == 6:
            # Straight sides only: the kernels take the element's Jacobian as constant.
            off = np.linalg.norm(pts[tri[:, 3:]] - 0.5 * (pts[tri[:, :3]] + pts[tri[:, [1, 2, 0]]]), axis=2)
            bad = off > 1e-6 * np.sqrt(scale)[:, None]
            if bad.any():
                k = int(np.flatnonzero(bad.any(axis=1))[0])
                raise MeshError(f"triangle {k} (nodes {tri[k].tolist()}) has a mid-side node {off[k].max():.3g} mm "
                                f"off its side's midpoint; valid: straight sides (mid nodes at the midpoints)")
        if (area < 0).any():
            k = int(np.flatnonzero(area < 0)[0])
            raise MeshError(f"triangle {k} (nodes {tri[k].tolist()}) is inverted: signed area {area[k]:.3g} mm^2; "
                            f"valid range is area > 0 (counter-clockwise node order)")
        unused = np.setdiff1d(np.arange(len(pts)), tri)
        if len(unused):
            # An unused node has no stiffness: the solve would fail as "singular matrix" without naming it.
            raise MeshError(f"points holds {len(unused)} node(s) no triangle uses, the first {unused[:5].tolist()} "
                            "(e.g. the geometry points of a gmsh file); valid: every node in some triangle "
                            "(drop them and renumber)")
        _, first, count = np.unique(np.sort(tri, axis=1), axis=0, return_index=True, return_counts=True)
        if (count > 1).any():
            k = int(first[np.flatnonzero(count > 1)[0]])
            raise MeshError(f"triangle {k} (nodes {tri[k].tolist()}) appears {int(count.max())} times; valid: each "
                            "triangle once (a repeat doubles its stiffness and hides its sides from the boundary)")
        edges = _boundary_edges(tri) if self.boundary_edges is None else np.asarray(self.boundary_edges, np.int32)
        for kind, sets in (("node_sets", self.node_sets), ("element_sets", self.element_sets)):
            for name, v in sets.items():
                # A boolean mask would become the indices 0 and 1, and floats would be truncated.
                if not (np.issubdtype(np.asarray(v).dtype, np.integer) or np.asarray(v).size == 0):
                    raise MeshError(f"{kind}[{name!r}] has dtype {np.asarray(v).dtype}; expected integer indices "
                                    "(for a boolean mask, np.flatnonzero(mask))")
        node_sets = {k: np.unique(np.asarray(v, dtype=np.int32)) for k, v in self.node_sets.items()}
        node_sets.setdefault("boundary", np.unique(edges).astype(np.int32))
        element_sets = {k: np.unique(np.asarray(v, dtype=np.int32)) for k, v in self.element_sets.items()}
        for name, idx in node_sets.items():
            if len(idx) and (idx[0] < 0 or idx[-1] >= len(pts)):
                raise MeshError(f"node_sets[{name!r}] holds node {idx[0] if idx[0] < 0 else idx[-1]}; "
                                f"valid range is [0, {len(pts) - 1}]")
        for name, idx in element_sets.items():
            if len(idx) and (idx[0] < 0 or idx[-1] >= len(tri)):
                raise MeshError(f"element_sets[{name!r}] holds element {idx[0] if idx[0] < 0 else idx[-1]}; "
                                f"valid range is [0, {len(tri) - 1}]")
        for arr in (pts, tri, edges, *node_sets.values(), *element_sets.values()):
            arr.flags.writeable = False
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "triangles", tri)
        object.__setattr__(self, "boundary_edges", edges)
        object.__setattr__(self, "node_sets", node_sets)
        object.__setattr__(self, "element_sets", element_sets)

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return len(self.points)

    @property
    def n_elements(self) -> int:
        """Number of triangles."""
        return len(self.triangles)

    @property
    def order(self) -> int:
        """Polynomial order of the elements: 1 (3 nodes) or 2 (6 nodes)."""
        return 1 if self.triangles.shape[1] == 3 else 2

    @property
    def corners(self) -> np.ndarray:
        """(m, 3) corner nodes of every element."""
        return self.triangles[:, :3]

    @property
    def boundary_sides(self) -> np.ndarray:
        """(k, 2) corner nodes of the boundary sides, body on the left: `boundary_edges` for linear
        elements; for quadratic ones each side's two segments joined into its chord."""
        if self.order == 1:
            return self.boundary_edges
        e = self.boundary_edges.reshape(-1, 2, 2)
        return np.ascontiguousarray(np.stack([e[:, 0, 0], e[:, 1, 1]], axis=1))

    @property
    def linear_triangles(self) -> np.ndarray:
        """Linear triangles through every node, for plotting and point location.

        The triangles themselves for a linear mesh; for a quadratic one each
        element's four sub-triangles, element e giving rows 4e .. 4e + 3.
        """
        if self.order == 1:
            return self.triangles
        t = self.triangles
        sub = np.stack([t[:, [0, 3, 5]], t[:, [3, 1, 4]], t[:, [5, 4, 2]], t[:, [3, 4, 5]]], axis=1)
        return np.ascontiguousarray(sub.reshape(-1, 3))

    def lump(self, element_values: np.ndarray) -> np.ndarray:
        """Nodal shares (n,) of a quantity given per element (m,), e.g. volume or mass.

        Linear elements give a third to each corner. Quadratic ones share
        through their four sub-triangles: 1/12 to each corner and 1/4 to each
        mid-side node, all positive (the consistent row sum would give the
        corners nothing). For masses; loads use `consistent_shares`.
        """
        return self._share(element_values, (1, 1, 1, 3, 3, 3), 12.0)

    def consistent_shares(self, element_values: np.ndarray) -> np.ndarray:
        """Nodal shares (n,) of a quantity uniform over each element (m,): the integrals of the shape
        functions, the consistent load of a uniform body force.

        Linear elements give a third to each corner, as `lump`; quadratic ones
        (straight-sided) give nothing to the corners and a third to each mid-side
        node.
        """
        return self._share(element_values, (0, 0, 0, 1, 1, 1), 3.0)

    def _share(self, element_values, quadratic: tuple, denominator: float) -> np.ndarray:
        """Each element's value split over its nodes, quadratic elements by `quadratic / denominator`."""
        v = np.asarray(element_values, dtype=np.float64)
        if v.shape != (self.n_elements,):
            raise MeshError(f"element_values has shape {v.shape}; expected ({self.n_elements},)")
        share = np.full(3, 1.0 / 3.0) if self.order == 1 else np.array(quadratic) / denominator
        out = np.zeros(self.n_nodes)
        np.add.at(out, self.triangles.ravel(), (v[:, None] * share[None, :]).ravel())
        return out

    def quadratic(self) -> "Mesh":
        """The same mesh with quadratic elements: a node at the middle of every edge.

        Element sets are kept. A node set takes the mid node of an edge whose
        ends are both in it if that edge lies on the boundary, belongs to an
        element whose three corners are in the set, or has an end inside the
        body (an interior line set's own edges); not that of an interior edge
        between two boundary nodes (a chord across a thin part or a corner of
        a boundary set).
        """
        if self.order == 2:
            return self
        t = self.triangles
        e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
        uniq, inv = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True)
        inv = inv.ravel()
        mid = self.n_nodes + inv.reshape(3, -1).T  # (m, 3): mid node of edges 01, 12, 20
        points = np.concatenate([self.points, 0.5 * (self.points[uniq[:, 0]] + self.points[uniq[:, 1]])])
        counts = np.bincount(inv, minlength=len(uniq))
        on_boundary = counts == 1
        boundary_node = np.zeros(self.n_nodes, bool)
        boundary_node[uniq[on_boundary]] = True
        reaches_inside = ~boundary_node[uniq].all(axis=1)
        node_sets = {}
        for name, idx in self.node_sets.items():
            if name == "boundary":
                continue
            inside = np.zeros(self.n_nodes, bool)
            inside[idx] = True
            both = inside[uniq].all(axis=1)
            full = inside[t].all(axis=1)
            in_full = np.zeros(len(uniq), bool)
            in_full[inv[np.tile(full, 3)]] = True
            extra = self.n_nodes + np.flatnonzero(both & (on_boundary | in_full | reaches_inside))
            node_sets[name] = np.concatenate([idx, extra])
        return Mesh(points, np.concatenate([t, mid], axis=1), None, node_sets, self.element_sets)

    def nodes(self, name: str) -> np.ndarray:
        """The node set `name`; the error lists the names that exist."""
        if name not in self.node_sets:
            raise MeshError(f"node set {name!r} does not exist; valid names are {sorted(self.node_sets)}")
        return self.node_sets[name]

    def interface(self, a: str, b: str) -> np.ndarray:
        """Nodes shared by the node sets `a` and `b` (e.g. the lattice-shell interface of the objective)."""
        return np.intersect1d(self.nodes(a), self.nodes(b)).astype(np.int32)

    def nodes_where(self, predicate) -> np.ndarray:
        """Indices of the nodes whose coordinates satisfy `predicate(x, y) -> bool array`."""
        return np.flatnonzero(predicate(self.points[:, 0], self.points[:, 1])).astype(np.int32)

    def with_sets(self, node_sets: Mapping[str, np.ndarray] | None = None,
                  element_sets: Mapping[str, np.ndarray] | None = None) -> "Mesh":
        """A copy with more (or replaced) named sets."""
        return Mesh(self.points, self.triangles, self.boundary_edges,
                    {**self.node_sets, **(node_sets or {})}, {**self.element_sets, **(element_sets or {})})


def signed_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed area of each triangle (of its corners, for quadratic ones), mm^2 (positive when counter-clockwise)."""
    a, b, c = (points[triangles[:, i]] for i in range(3))
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def boundary_side_mask(tri: np.ndarray) -> np.ndarray:
    """(3m,) whether each corner side of the triangles (m, 3 or 6) is on the boundary, the sides in the order
    of `np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])`: side s of triangle k at s m + k.
    A side used by one triangle only is a boundary side."""
    key = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return counts[inv.ravel()] == 1


def _boundary_edges(tri: np.ndarray) -> np.ndarray:
    # Edges of CCW triangles taken in their own order have the triangle on the
    # left; an edge used by one triangle only is a boundary edge. A quadratic
    # side becomes two segments through its mid node, in the same order.
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    boundary = boundary_side_mask(tri)
    if tri.shape[1] == 6:
        mid = np.concatenate([tri[:, 3], tri[:, 4], tri[:, 5]])[boundary]
        a, b = e[boundary].T
        return np.ascontiguousarray(np.stack([np.stack([a, mid], 1), np.stack([mid, b], 1)], 1).reshape(-1, 2),
                                    dtype=np.int32)
    return np.ascontiguousarray(e[boundary], dtype=np.int32)


def as_polygon(geometry, name: str = "geometry") -> Polygon | MultiPolygon:
    """A valid shapely (Multi)Polygon from a polygon, a trimesh Path2D, a closed ring or a closed (k, 2) outline.

    An outline given as vertices must close: its last vertex equals its first.
    """
    if isinstance(geometry, (Polygon, MultiPolygon)):
        poly = geometry
    elif hasattr(geometry, "polygons_closed"):
        # A trimesh Path2D: its closed loops, nested by even-odd (a loop inside another is a hole).
        loops = [p for p in geometry.polygons_closed if p is not None]
        if not loops:
            raise MeshError(f"{name} (a trimesh path) has no closed loop; a polygon outline must end where it starts")
        poly = loops[0]
        for loop in loops[1:]:
            poly = poly.symmetric_difference(loop)
    elif isinstance(geometry, BaseGeometry):
        if not isinstance(geometry, (LineString, LinearRing)):
            raise MeshError(f"{name} is a {geometry.geom_type}; expected Polygon, MultiPolygon or a closed ring")
        if not geometry.is_closed:
            c = np.asarray(geometry.coords)
            raise MeshError(f"{name} does not close: first vertex {c[0].tolist()} != last vertex {c[-1].tolist()}; "
                            f"a polygon outline must end where it starts")
        poly = Polygon(geometry.coords)
    else:
        c = np.asarray(geometry, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 2 or len(c) < 4:
            raise MeshError(f"{name} has shape {c.shape}; expected a closed outline of (k >= 4, 2) vertices")
        if not np.allclose(c[0], c[-1], rtol=0, atol=_TOLERANCE * max(1.0, np.ptp(c))):
            raise MeshError(f"{name} does not close: first vertex {c[0].tolist()} != last vertex {c[-1].tolist()}; "
                            f"a polygon outline must end where it starts")
        poly = Polygon(c)
    if not poly.is_valid:
        raise MeshError(f"{name} is not a valid polygon: {shapely.validation.explain_validity(poly)}")
    if poly.is_empty or poly.area <= 0:
        raise MeshError(f"{name} has area {poly.area}; valid range is area > 0")
    return poly


def mesh_polygon(geometry, size: float, regions: Mapping[str, BaseGeometry] | None = None,
                 min_angle: float = 30.0, size_at: Callable[[np.ndarray], np.ndarray] | None = None) -> Mesh:
    """Mesh a polygon with holes (or several) into quality triangles of edge length about `size` mm.

    geometry: shapely Polygon / MultiPolygon, trimesh Path2D, a closed ring, or a closed (k, 2) outline.
    size: target edge length, mm; triangles are no larger than an equilateral one of this edge.
    regions: name -> shapely geometry. Areal regions (polygons) put their
        boundaries into the mesh as element edges and give an element set
        (triangles whose centroid lies inside) and a node set (nodes of those
        triangles). Line or point regions (load patches on the boundary) give a
        node set of the nodes within a tolerance of the geometry.
    min_angle: smallest triangle angle, degrees, in (0, 34].
    size_at: a size field, as gmsh's: (k, 2) points -> (k,) target edge lengths, mm, capped at `size`.
        The mesh is refined (Triangle's -r) until no triangle is larger than an equilateral one of
        the edge the field gives at its centroid; for grading towards singular points.
    """
    poly = as_polygon(geometry)
    if not (np.isfinite(size) and size > 0):
        raise MeshError(f"size = {size} is outside the valid range (0, inf) mm")
    if not 0 < min_angle <= 34:
        raise MeshError(f"min_angle = {min_angle} is outside the valid range (0, 34] degrees")
    regions = dict(regions or {})
    lines = [poly.boundary]
    extent = max(1.0, float(np.max(np.ptp(np.asarray(poly.bounds).reshape(2, 2), axis=0))))
    grown = None  # the polygon grown by far less than any feature, for the line regions
    for name, geom in regions.items():
        if not isinstance(geom, BaseGeometry) or geom.is_empty:
            raise MeshError(f"regions[{name!r}] is {geom!r}; expected a non-empty shapely geometry")
        if geom.geom_type in ("Polygon", "MultiPolygon"):
            lines.append(geom.boundary.intersection(poly))
        elif geom.geom_type in ("LineString", "MultiLineString", "LinearRing"):
            # Clipped to the grown polygon: a line that lies along the boundary (a load patch) is partly
            # "outside" the polygon itself by round-off, and would lose its ends.
            grown = poly.buffer(_TOLERANCE * extent) if grown is None else grown
            lines.append(geom.intersection(grown))
    # union_all on a fine precision grid nodes the linework robustly: lines
    # that cross or touch are split at one shared, snapped vertex (a T-junction
    # left unsplit by round-off makes Triangle fail or refine without end).
    # A power of ten keeps round coordinates exact; it is far above round-off
    # and far below any feature.
    grid = 10.0 ** np.floor(np.log10(0.1 * _TOLERANCE * extent))
    linework = shapely.union_all([g for g in lines if not g.is_empty and g.length > 0], grid_size=grid)
    vertices, segments = _pslg(linework)
    holes = [np.asarray(Polygon(r).representative_point().coords[0])
             for p in getattr(poly, "geoms", [poly]) for r in p.interiors]
    spec = {"vertices": vertices, "segments": segments}
    if holes:
        spec["holes"] = np.array(holes)
    max_area = np.sqrt(3.0) / 4.0 * size**2
    # Triangle reads the area bound's digits and point only: an exponent ("9.7e-05", which .17g writes below
    # 1e-4) ends the number, and the bound was silently dropped for sizes below 0.0152 mm. Positional digits
    # that round-trip give the same double.
    area = np.format_float_positional(max_area, unique=True, trim="-")
    out = _triangle.triangulate(spec, f"pq{min_angle:g}a{area}Q")
    for _ in range(_REFINE_PASSES if size_at is not None else 0):
        cen = out["vertices"][out["triangles"]].mean(axis=1)
        edge = np.minimum(size, np.asarray(size_at(cen), dtype=np.float64))
        if not np.all(edge > 0):
            raise MeshError(f"size_at gave {float(np.min(edge)):g} mm; expected edge lengths in (0, inf) mm")
        target = np.sqrt(3.0) / 4.0 * edge**2
        if np.all(np.abs(signed_areas(out["vertices"], out["triangles"])) <= target * (1 + 1e-9)):
            break
        out = _triangle.triangulate(dict(out, triangle_max_area=target), f"rpq{min_angle:g}aQ")
    pts = np.asarray(out["vertices"], dtype=np.float64)
    tri = np.asarray(out["triangles"], dtype=np.int32)
    # Triangle (the program) eats triangles outside the segments from the convex
    # hull; drop any left outside the polygon (e.g. a gap between two polygons
    # closed off by another region's lines) and any unused node.
    cen = pts[tri].mean(axis=1)
    tri = tri[shapely.contains_xy(poly, cen[:, 0], cen[:, 1])]
    used = np.unique(tri)
    remap = np.full(len(pts), -1, np.int64)
    remap[used] = np.arange(len(used))
    pts, tri = pts[used], remap[tri].astype(np.int32)
    flip = signed_areas(pts, tri) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    node_sets, element_sets = {}, {}
    cen = pts[tri].mean(axis=1)
    tol = 1e-6 * size
    for name, geom in regions.items():
        if geom.geom_type in ("Polygon", "MultiPolygon"):
            el = np.flatnonzero(shapely.contains_xy(geom, cen[:, 0], cen[:, 1]))
            element_sets[name] = el
            node_sets[name] = np.unique(tri[el])
        else:
            d = shapely.distance(geom, shapely.points(pts))
            node_sets[name] = np.flatnonzero(d <= tol)
        if not len(node_sets[name]):
            raise MeshError(f"regions[{name!r}] touches no node of the mesh; it must overlap the geometry")
    return Mesh(pts, tri, None, node_sets, element_sets)


def _pslg(linework: BaseGeometry) -> tuple[np.ndarray, np.ndarray]:
    # Vertices and segments of noded, grid-snapped linework (equal coordinates are one vertex).
    parts = getattr(linework, "geoms", [linework])
    coords, segs = [], []
    start = 0
    for part in parts:
        if part.geom_type not in ("LineString", "LinearRing"):
            continue
        c = np.asarray(part.coords)
        coords.append(c)
        idx = np.arange(start, start + len(c))
        segs.append(np.stack([idx[:-1], idx[1:]], axis=1))
        start += len(c)
    vertices, inv = np.unique(np.concatenate(coords), axis=0, return_inverse=True)
    seg = inv.ravel()[np.concatenate(segs)]
    seg = seg[seg[:, 0] != seg[:, 1]]
    seg = np.unique(np.sort(seg, axis=1), axis=0)
    return vertices, seg.astype(np.int32)


def rectangle_mesh(length: float, height: float, nx: int, ny: int, diagonal: str = "alternate") -> Mesh:
    """A structured mesh of the rectangle [0, length] x [0, height] with nx x ny cells, two triangles each.

    diagonal: "right" (every cell split along the same diagonal) or
        "alternate" (the split alternates like a chessboard, so the mesh has no
        preferred direction).
    """
    if not (length > 0 and height > 0):
        raise MeshError(f"length, height = {length}, {height}; valid range is > 0 mm each")
    if nx < 1 or ny < 1:
        raise MeshError(f"nx, ny = {nx}, {ny}; valid range is >= 1 each")
    if diagonal not in ("right", "alternate"):
        raise MeshError(f"diagonal = {diagonal!r}; valid values are 'right', 'alternate'")
    x, y = np.meshgrid(np.linspace(0, length, nx + 1), np.linspace(0, height, ny + 1))
    pts = np.stack([x.ravel(), y.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    n0 = j * (nx + 1) + i
    n1, n2, n3 = n0 + 1, n0 + nx + 2, n0 + nx + 1
    alt = ((i + j) % 2 == 1) if diagonal == "alternate" else np.zeros_like(i, bool)
    t1 = np.where(alt[:, None], np.stack([n0, n1, n3], 1), np.stack([n0, n1, n2], 1))
    t2 = np.where(alt[:, None], np.stack([n1, n2, n3], 1), np.stack([n0, n2, n3], 1))
    return Mesh(pts, np.concatenate([t1, t2]).astype(np.int32))


def map_mesh(mesh: Mesh, corners: Sequence[Sequence[float]]) -> Mesh:
    """Map a mesh of the unit square [0, 1]^2 bilinearly onto the quadrilateral `corners` (CCW from (0,0))."""
    c = np.asarray(corners, dtype=np.float64)
    if c.shape != (4, 2):
        raise MeshError(f"corners has shape {c.shape}; expected (4, 2)")
    s, t = mesh.points[:, 0:1], mesh.points[:, 1:2]
    p = (1 - s) * (1 - t) * c[0] + s * (1 - t) * c[1] + s * t * c[2] + (1 - s) * t * c[3]
    return Mesh(p, mesh.triangles, None, {k: v for k, v in mesh.node_sets.items() if k != "boundary"},
                mesh.element_sets)
