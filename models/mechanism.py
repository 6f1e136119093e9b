"""Geometry of the docking mechanism: the male tab from the topology, the lattice in it, markers and wires.

Everything here is in the tab's own frame: origin at the midpoint of the
neck line (where the tab joins its module; the remainder of the limb is the
fixed boundary), x along the edge (from the edge's first vertex toward its
second), y along the tab's axis toward its free end, mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np
from shapely.geometry import LineString, Point, Polygon, box
from shapely.geometry.polygon import orient
from shapely import affinity
from shapely.ops import substring, unary_union

from models import portable as pf
from models.curves import JigsawCurve
from models.errors import ParameterError, check_range
from models.lattice import Design, LatticeSpec, lattice_region, row_edges
from models.solids import make_solid
from models.topology import DockFeature, build_topology

POSITIONS = ("upper", "lower")
_TIP_RADIUS = 0.1  # mm: the voids' sharp corners are cut back to this size, as a moulded part's are
_PATCH_CLEAR = 0.15  # mm: the outline's vertices this close to a load patch's end are left out


@dataclass(frozen=True)
class TopologyParams:
    """The module the mechanism sits in (NOTES.md: the paper gives none of these)."""

    solid: str = "cube"
    edge: float = 180.0
    """Edge length a, mm."""
    A: float = 0.3
    C: float = 0.10
    theta: float = 80.0
    """With a = 180 mm, C = 0.10 and theta = 80 degrees the male tabs wrap the 25 x 15 mm
    lattice with about 1.5 mm of shell (a smaller tab cannot hold it, a larger one buries it)."""
    n: int = 2


@dataclass(frozen=True)
class MechanismParams:
    """Placement of the lattice and the SMA wires in the tab."""

    topology: TopologyParams = field(default_factory=TopologyParams)
    lattice: LatticeSpec = field(default_factory=LatticeSpec)
    shell: float = 1.5
    """Shell thickness between the lattice's top and the tab's free end, mm."""
    min_side_shell: float = 0.8
    """Least shell left beside the lattice's corners, mm (else the geometry is rejected)."""
    wire_heights: tuple[float, ...] = (0.35, 0.85)
    """Heights of the SMA wires, as fractions of the lattice height above its bottom edge."""
    patch_length: float = 1.5
    """Length of the tab's side taken by each rigid load patch, mm."""
    wire_offsets: tuple[tuple[float, float], ...] | None = None
    """Per wire, the (left, right) shift of its anchors along the tab's axis from `wire_heights`, mm (+ up):
    a wire out of its routing channel on one side, which the paper blames for a reversed buckling of the
    upper position's top edge. None: every wire level."""

    def __post_init__(self):
        check_range("shell", self.shell, 0.0, np.inf, lo_open=True, hi_open=True)
        check_range("min_side_shell", self.min_side_shell, 0.0, np.inf, hi_open=True)
        check_range("patch_length", self.patch_length, 0.0, np.inf, lo_open=True, hi_open=True)
        if not self.wire_heights or not all(0.0 <= h <= 1.0 for h in self.wire_heights):
            raise ParameterError("wire_heights", self.wire_heights,
                                 "one or more fractions of the lattice height in [0, 1]")
        if self.wire_offsets is not None:
            try:
                offsets = np.asarray(self.wire_offsets, dtype=float)
            except (TypeError, ValueError):
                offsets = np.empty(0)
            if offsets.shape != (len(self.wire_heights), 2) or not np.all(np.isfinite(offsets)):
                raise ParameterError("wire_offsets", self.wire_offsets,
                                     f"{len(self.wire_heights)} finite (left, right) pairs in mm, one per wire")
            # as tuples of floats, whatever sequence was given: the parameters stay hashable and comparable
            object.__setattr__(self, "wire_offsets", tuple(map(tuple, offsets.tolist())))

    @property
    def anchor_offsets(self) -> np.ndarray:
        """(wires, 2) `wire_offsets` as an array, zeros for level wires, mm."""
        return np.zeros((len(self.wire_heights), 2)) if self.wire_offsets is None else np.array(self.wire_offsets)


@dataclass(frozen=True)
class Tab:
    """A male tab (or, for reference, a female slot) in the tab frame.

    The tab frame: origin at the neck's midpoint, x along the neck from its first corner to its second
    ('left' to 'right'), y from the neck into the tab. It is not always a rotation of the module's planar
    chart: y is turned into the tab, so for both docking positions of the default topology the frame is the
    chart mirrored (determinant -1), the tab as seen from the module's other face. 'Left' and 'right'
    (markers L/R, `wire_offsets`, the sides' angles) and a measurement's tab-frame coordinates are of this
    frame: mirror a photograph of the modules' outer face (x -> -x) before registering it.
    """

    position: str
    outline: np.ndarray
    """Closed outline (N, 2) from the left neck corner over the free end to the right neck corner, mm."""
    neck: np.ndarray
    """Left and right neck corners (2, 2), on y = 0."""
    tip: np.ndarray
    """Left and right corners of the free end (2, 2): the widest points."""
    female_neck_width: float
    """Narrowest width of the female slot this tab docks into, mm (undeformed)."""

    @property
    def polygon(self) -> Polygon:
        return Polygon(self.outline)

    @property
    def side_angles(self) -> tuple[float, float]:
        """Angle (degrees) of the left and right sides to the neck line, inside the tab."""
        (l0, r0), (l1, r1) = self.neck, self.tip
        left = np.degrees(pf.arctan2(l1[1] - l0[1], l0[0] - l1[0]))
        right = np.degrees(pf.arctan2(r1[1] - r0[1], r1[0] - r0[0]))
        return float(left), float(right)

    def side(self, which: str) -> np.ndarray:
        """The outline of the 'left' or 'right' side, from its neck corner to its free-end corner."""
        k = int(np.argmin(np.linalg.norm(self.outline - self.tip[0 if which == "left" else 1], axis=1)))
        return self.outline[: k + 1] if which == "left" else self.outline[k:][::-1]

    def width_at(self, y: float) -> tuple[float, float]:
        """x of the left and right outer boundary at height y, mm."""
        x0, _, x1, _ = self.polygon.bounds
        cut = self.polygon.intersection(LineString([(x0 - 1, y), (x1 + 1, y)]))
        if cut.is_empty:
            raise ParameterError("height", y, f"(0, {self.tip[:, 1].min():.3g}) mm inside the tab")
        xs = np.asarray([c for g in getattr(cut, "geoms", [cut]) for c in g.coords])[:, 0]
        return float(xs.min()), float(xs.max())


def _frame(feature: DockFeature) -> tuple[np.ndarray, np.ndarray]:
    origin = feature.neck.mean(axis=0)
    ex = pf.unit(feature.neck[1] - feature.neck[0])
    ey = np.array([-ex[1], ex[0]])
    if pf.dot(feature.bottom.mean(axis=0) - origin, ey) < 0:
        ey = -ey
    return origin, np.stack([ex, ey])


@cache
def male_tab(position: str, topology: TopologyParams = TopologyParams()) -> Tab:
    """The upper or lower male tab of the first module's first edge, planar configuration."""
    if position not in POSITIONS:
        raise ParameterError("position", position, " or ".join(POSITIONS))
    t = topology
    topo = build_topology(make_solid(t.solid, t.edge), JigsawCurve(t.edge, A=t.A, C=t.C, theta=t.theta, n=t.n))
    feats = [f for f in topo.modules[0].features if f.slot == 0]
    male = next(f for f in feats if f.kind == "male" and f.side == position)
    # The slot it docks into: the opposite side's female (upper male -> lower female).
    female = next(f for f in feats if f.kind == "female" and f.side != position)
    origin, basis = _frame(male)

    def local(p):
        return pf.transform(np.asarray(p) - origin, basis)

    return Tab(position=position, outline=local(male.outline), neck=local(male.neck),
               tip=local(male.bottom), female_neck_width=female.neck_width)


@dataclass(frozen=True)
class Mechanism:
    """The 2D domain of one docking position with its named parts, in the tab frame."""

    tab: Tab
    design: Design
    region: Polygon
    """Material: the tab minus the lattice's voids."""
    lattice_box: Polygon
    markers: np.ndarray
    """(6, 2) interface points between lattice and shell where Eq. 4 is evaluated: left side then right side."""
    u_des: np.ndarray
    """(6,) desired x-displacement at the markers (sides turned vertical), mm."""
    wire_y: np.ndarray
    """Nominal heights of the wires (their anchors before `MechanismParams.wire_offsets`), mm."""
    wire_ends: np.ndarray
    """(wires, 2, 2): the left and right end of each wire on the tab's outer sides, mm."""
    patches: tuple[tuple[LineString, LineString], ...]
    """The rigid load patches on the outer sides, left and right, per wire."""

    @property
    def patch_ends(self) -> np.ndarray:
        """(4 x wires, 2) the ends of the rigid patches, vertices of `region`."""
        return _ends(self.patches)

    @property
    def wire_lengths(self) -> np.ndarray:
        """Free length of each wire: the mechanism's width at its height, mm."""
        return np.linalg.norm(self.wire_ends[:, 1] - self.wire_ends[:, 0], axis=1)


def build_mechanism(design: Design, position: str, params: MechanismParams = MechanismParams()) -> Mechanism:
    """Place the lattice of `design` in the male tab at `position` and name its parts."""
    spec = params.lattice
    tab = male_tab(position, params.topology)
    tab_poly = tab.polygon
    # The lattice hangs `shell` below the free end, centred where the tab's sides are at its mid-height.
    x_tip_mid = 0.5 * (tab.tip[0, 0] + tab.tip[1, 0])
    tip_y = tab_poly.intersection(LineString([(x_tip_mid, 0), (x_tip_mid, 2 * tab.tip[:, 1].max())])).bounds[3]
    y_top = tip_y - params.shell
    y_bot = y_top - spec.H
    xl, xr = tab.width_at(y_bot + spec.H / 2)
    x_left = 0.5 * (xl + xr) - spec.L / 2
    frame = box(x_left, y_bot, x_left + spec.L, y_top)
    margin = tab_poly.exterior.distance(Point(x_left, y_bot)), tab_poly.exterior.distance(Point(x_left + spec.L, y_bot))
    if y_bot <= 0 or not tab_poly.contains(frame) or min(margin) < params.min_side_shell:
        raise ParameterError(
            "topology", params.topology, "a module whose male tab holds the lattice with its shell",
            why=f"the {spec.L:g} x {spec.H:g} mm lattice leaves {min(margin):.3g} mm of shell beside its lower corners "
                f"in the {position} tab (need {params.min_side_shell:g} mm); enlarge the edge or C")
    wire_y = y_bot + np.asarray(params.wire_heights) * spec.H
    ends, patches = [], []
    for y, (dl, dr) in zip(wire_y, params.anchor_offsets):
        if not (0 < min(y + dl, y + dr) and max(y + dl, y + dr) < tab.tip[:, 1].min()):
            name = "wire_heights" if params.wire_offsets is None else "wire_offsets"
            raise ParameterError(name, getattr(params, name),
                                 f"anchors within (0, {tab.tip[:, 1].min():.3g}) mm of the neck in the {position} tab",
                                 why=f"a wire's anchors would sit at {y + dl:.3g} and {y + dr:.3g} mm")
        (a, _), (_, b) = tab.width_at(y + dl), tab.width_at(y + dr)
        ends.append([(a, y + dl), (b, y + dr)])
        patches.append(tuple(_side_patch(tab_poly, x, yy, params.patch_length) for x, yy in ((a, y + dl), (b, y + dr))))
    lattice = affinity.translate(lattice_region(design, spec), x_left, y_bot)
    region = outline_through(tab_poly, _ends(patches)).difference(_clean(frame.difference(lattice)))
    if region.geom_type != "Polygon":
        raise ParameterError("design", str(design), "designs whose mechanism is one connected region")
    ys = y_bot + row_edges(design)[1:]
    left_deg, right_deg = tab.side_angles
    markers = np.array([(x_left, y) for y in ys] + [(x_left + spec.L, y) for y in ys])
    # Eq. 4: u_des = h cot(theta) inward, h the undeformed height above the neck.
    u_des = np.concatenate([ys / pf.tan(np.radians(left_deg)), -ys / pf.tan(np.radians(right_deg))])
    return Mechanism(tab=tab, design=design, region=region, lattice_box=frame, markers=markers, u_des=u_des,
                     wire_y=wire_y, wire_ends=np.array(ends), patches=tuple(patches))


def reentrant_corners(poly: Polygon, min_angle: float = 200.0) -> np.ndarray:
    """(k, 2) vertices of `poly` where the material's angle exceeds `min_angle` degrees.

    The stress is singular at such a corner (Williams), and a uniform mesh converges slowly there: the
    lattice's void tips are such corners, two to a bevel.
    """
    poly = orient(poly, 1.0)  # material on the left of every ring
    out = []
    for ring in (poly.exterior, *poly.interiors):
        c = np.asarray(ring.coords)[:-1]
        a, b = c - np.roll(c, 1, axis=0), np.roll(c, -1, axis=0) - c
        turn = np.degrees(pf.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], pf.dot(a, b)))
        out.append(c[180.0 - turn > min_angle])
    return np.concatenate(out)


def _clean(voids, radius: float = _TIP_RADIUS):
    """The voids with their sharp corners bevelled, and without boolean-operation debris.

    Clipping beams at the box edges leaves slivers far thinner than an
    element, and the wedges beside the lattice end in tips of 13 degrees or
    less; a mesher refines into them and contact sees boundary vertices
    micrometres from the opposite wall (a rest gap narrower than the barrier,
    which made such designs crawl). Bevelled rather than rounded: an arc of
    this radius would put micrometre edges into the mesh.
    """
    parts = [v.buffer(-radius, join_style="bevel").buffer(radius, join_style="bevel").simplify(radius / 4)
             for v in getattr(voids, "geoms", [voids])]
    return unary_union([p for p in parts if not p.is_empty and p.area > radius**2])


def _side_patch(tab_poly: Polygon, x: float, y: float, length: float) -> LineString:
    """The stretch of the tab's outer boundary of the given length centred at (x, y)."""
    ring = LineString(tab_poly.exterior.coords)
    s = ring.project(Point(x, y))
    return substring(ring, s - length / 2, s + length / 2)


def _ends(patches) -> np.ndarray:
    return np.array([line.coords[k] for pair in patches for line in pair for k in (0, -1)])


def outline_through(poly: Polygon, points: np.ndarray, clear: float = _PATCH_CLEAR) -> Polygon:
    """`poly` with `points` (on its exterior, or projected onto it) made vertices of it, and its vertices
    within `clear` of them along the outline left out; with clear > 0 a point that falls on a vertex
    takes its place.

    The load patches' ends: as vertices of the outline they are nodes of every mesh, so that each mesh
    holds the same rigid patch (without them a patch ended at the last node on it, 0.1 mm short on one
    mesh and not on the next, and at 0.1 A the markers moved by more on each halving of the element
    size). A vertex a micrometre from an end would leave an edge too short for the contact barrier;
    leaving it out moves the outline by its distance from the new chord (below a micrometre here).
    """
    ring = LineString(poly.exterior.coords)
    coords = np.asarray(ring.coords)[:-1]
    s = np.array([ring.project(Point(c)) for c in coords])
    at = np.array([ring.project(Point(p)) for p in points])
    gap = np.abs(s[:, None] - at[None, :])
    keep = np.min(np.minimum(gap, ring.length - gap), axis=1) >= clear
    order = np.argsort(np.concatenate([s[keep], at]), kind="stable")
    on = np.array([ring.interpolate(a).coords[0] for a in at])  # the points as the outline has them
    return Polygon(np.concatenate([coords[keep], on])[order], [r.coords for r in poly.interiors])
