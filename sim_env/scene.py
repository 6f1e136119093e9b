"""MuJoCo scene of docked soft modules built from the topology generator's planar outlines.

Each module is one MuJoCo flex of dimension 2 (triangles) lying flat on a
ground plane: the module's planar outline, shrunk by `SceneParams.gap / 2` so
that two docked modules leave the clearance the flex radius needs (with
dim = 2 the radius inflates every triangle in the plane, TECH_NOTES), resampled
finely on the docked edge (the jigsaw tabs and slots are the real geometry)
and coarsely elsewhere, and triangulated with `triangle`.

Why dim = 2 and this resolution (measured on this machine): in MuJoCo 4.0.1 a
2D flex has no elasticity unless `elastic2d` is set, and with it the
elasticity needs integrator="discrete". Two modules of 400 vertices each
(5 mm on the docked edge, 14 mm elsewhere) ran 45-50 steps/s at any timestep
from 4 to 20 ms; 230 vertices each (5 mm / 25 mm, interior triangles up to
800 mm^2) ran 95 steps/s at 20 ms, real-time factor 1.9, which puts 120
cycles of a 4 s gait near 4 minutes. A 3D flex of one layer of tetrahedra
doubles the vertices and TECH_NOTES measured it 4-7x slower per step.
The interlock is planar (the tab leaves its slot in the module plane), which a
2D flex represents; the price is that the out-of-plane thickness is only the
flex's contact radius, so a tab can also leave its slot by riding up over it.

Units inside `sim_env` are SI (m, kg, N, s); the topology is in mm.

The milligram-vertex trap (TECH_NOTES: interlocks pull apart at tiny forces
because MuJoCo's contact softness acts on accelerations, i.e. force over
mass). The modules here weigh about 0.5 kg over 230 vertices (2 g each, not
milligrams), and the gait is quasi-static, so every vertex mass is
multiplied by `mass_scale` and gravity divided by it: weight, and with it
the ground's Coulomb limit mu N, is unchanged. Below that limit MuJoCo's soft
friction does not stick but creeps, at a speed proportional to the force over
`mass_scale` (a flex square pushed at half its limit: 1.31 / 0.244 / 0.0245 mm/s
at x5 / x30 / x300 with the default elliptic cone; 2.1 / 0.36 / 0.036 with the
pyramidal), so `mass_scale` is a friction parameter too: the ground acts as a
viscous drag below the limit. Inertia grows, contacts get stiffer in force
terms, and the flex runs stably at a 20 ms timestep. Contact softness is set
by `solref` (time constant >= 2 timesteps, MuJoCo's rule; damping ratio 1).
Measured on the pull-out test (`sim_env.pullout`, frictionless ground, the
elliptic cone): the load rate matters, because a loaded tab creeps out of its
slot through the soft contacts (0.19 N on a ramp to 1 N over 4.5 s, 0.14 N
over 8 s, 0.055 N over 64 s, 0.033 N over 256 s); mass x5, x30 and x300 held
0.093, 0.19 and 0.45 N at 0.22 N/s, and 0.022, 0.055 and 0.15 N at 1/64 N/s;
a contact time constant of 0.2 s instead of 0.04 s lowered 0.19 N to 0.16 N.
The default (x30, 0.04 s) matches the 2D FEM's 0.196 N on the 4.5 s ramp
(`sim_env.pullout.PULL_RAMP`, tests/sim_env/test_mujoco_pullout.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
import shapely
import triangle
from shapely.geometry import LineString, Point, Polygon

from models.curves import JigsawCurve
from models.errors import ParameterError, check_range
from models.mechanism import TopologyParams
from models.solids import make_solid
from models.topology import Topology, build_topology, rigid_fit

MM = 1e-3  # m per mm
DRAGON_SKIN_MU = 2 * 0.0778e6  # Pa, mu = 2 C10 (NOTES.md 3)
ANCHOR_MASS = 1e6  # mass factor of anchored vertices (test fixtures)
_DOCK_ZONE = 30.0  # mm: boundary this close to the shared edge gets the docked edge's spacing
_SLOT_FRAME_RADIUS = 45.0  # mm: the female module's vertices this close to a slot define its local frame


@dataclass(frozen=True)
class SceneParams:
    """Geometry resolution, material and contact of the scene. Lengths in mm unless stated."""

    topology: TopologyParams = field(default_factory=TopologyParams)
    dock_spacing: float = 5.0
    """Boundary vertex spacing along the docked edge (tabs and slots), mm."""
    free_spacing: float = 25.0
    """Boundary vertex spacing elsewhere, mm."""
    max_area: float = 800.0
    """Largest interior triangle, mm^2."""
    radius: float = 0.8
    """Flex contact radius, mm: half the contact thickness, and it inflates triangles in the plane."""
    gap: float = 2.4
    """Clearance between docked outlines, mm; must exceed twice the radius."""
    thickness: float = 10.0
    """Module thickness for elasticity and mass, mm (the FEM's out-of-plane thickness)."""
    young: float = 3 * DRAGON_SKIN_MU
    """Young's modulus, Pa (incompressible Neo-Hookean: E = 3 mu = 0.467 MPa)."""
    poisson: float = 0.45
    """Poisson ratio (MuJoCo's St Venant-Kirchhoff needs < 0.5)."""
    tab_young_scale: float = 1.0
    """Young's modulus of the male tab regions relative to `young` (the lattice's effective stiffness)."""
    density: float = 1070.0
    """kg/m^3 (Dragon Skin 10: 1.07 g/cm^3)."""
    damping: float = 0.02
    """Flex elasticity damping, s (Rayleigh-like stiffness-proportional)."""
    mass_scale: float = 30.0
    """Vertex masses x this, gravity / this (quasi-static gait; see the module docstring)."""
    timestep: float = 0.02
    """s."""
    ground_friction: float = 0.8
    """Silicone on the test surface (sliding). The ground has contact priority, so this, not the
    larger of it and `flex_friction` (MuJoCo's default mixing), is the ground contacts' friction."""
    flex_friction: float = 1.0
    """Silicone on silicone, between modules (the paper's Abaqus model used 1.0)."""
    solref_timeconst: float = 0.04
    """Contact time constant, s (>= 2 timesteps)."""
    solref_dampratio: float = 1.0
    cone: str = "elliptic"
    """MuJoCo's friction cone. "elliptic" (the default) is Coulomb's |f_t| <= mu N in every direction.
    "pyramidal" is a diamond in each contact's tangent axes, |f_1| + |f_2| <= mu N: on the ground, whose
    axes are the world's, it holds mu N along x or y but 0.71 mu N at 45 degrees (tests/sim_env/
    test_ground_friction.py), and turning the pair by 45 degrees in the world raised its 120-cycle slip by
    22-33 % (docs/gait.md). The gait and the pull-out were measured with the pyramidal cone until
    2026-12-22; `sim_env.pullout.PULL_RAMP` is the elliptic cone's."""
    impratio: float = 1.0
    """MuJoCo's ratio of the friction rows' impedance to the normal's, under the elliptic cone: above 1 the
    soft friction creeps less below its limit."""

    def __post_init__(self):
        for name in ("dock_spacing", "free_spacing", "max_area", "radius", "thickness", "young",
                     "tab_young_scale", "density", "damping", "mass_scale", "timestep", "ground_friction",
                     "flex_friction", "solref_timeconst", "solref_dampratio", "impratio"):
            check_range(name, getattr(self, name), 0.0, np.inf, lo_open=True, hi_open=True)
        check_range("poisson", self.poisson, 0.0, 0.5, hi_open=True)
        if self.cone not in ("elliptic", "pyramidal"):
            raise ParameterError("cone", self.cone, "'elliptic' or 'pyramidal'")
        if not self.gap > 2 * self.radius:
            raise ParameterError("gap", self.gap, f"(2 radius = {2 * self.radius:g}, inf) mm",
                                 why="the flex radius inflates the triangles in the plane")
        if self.solref_timeconst < 2 * self.timestep:
            raise ParameterError("solref_timeconst", self.solref_timeconst,
                                 f"[2 timestep = {2 * self.timestep:g}, inf) s")


@dataclass(frozen=True)
class DockPosition:
    """One docking position of the shared edge, in the scene's rest frame."""

    name: str
    """'outer_1', 'inner_2', 'inner_3', 'outer_4' (k along the edge)."""
    k: int
    row: str
    male: int
    """Index (in the scene) of the module owning the male tab."""
    tab: np.ndarray
    """Vertex ids (in the male module's flex) inside the tab."""
    slot: np.ndarray
    """Vertex ids (in the female module's flex) around the slot, for its local frame."""
    axis: np.ndarray
    """Unit pull-out direction (from the tab's free end to its neck), xy."""
    lock_height: float
    """Depth of the tab from its neck line to its free end, m."""


@dataclass(frozen=True)
class ModuleMesh:
    """A module's flex: rest vertices (V, 2) m in the scene frame, triangles, limbs."""

    topology_index: int
    points: np.ndarray
    triangles: np.ndarray
    corners: np.ndarray
    """(n_limbs, 2): the face's vertices (limb ends), m."""
    docked_slot: int | None
    """The limb slot of the shared edge (idle in the gait), or None."""
    tab_mask: np.ndarray
    """(T,) bool: triangles inside a male tab of the docked edge."""

    @property
    def centre(self) -> np.ndarray:
        return self.corners.mean(axis=0)


@dataclass(frozen=True, eq=False)
class Scene:
    """A compiled scene and the index maps the gait and the metrics need."""

    params: SceneParams
    model: mujoco.MjModel
    modules: tuple[ModuleMesh, ...]
    positions: tuple[DockPosition, ...]
    qadr: tuple[np.ndarray, ...]
    """Per module: (V, 3) qpos addresses of its vertices' x, y, z slides."""
    dofadr: tuple[np.ndarray, ...]
    """Per module: (V, 3) dof addresses."""
    z0: float
    """Rest height of the sheet above the ground, m."""
    vertex_mass: tuple[np.ndarray, ...]
    """Per module: (V,) physical vertex masses, kg (before mass scaling)."""

    def vertices(self, data: mujoco.MjData, module: int) -> np.ndarray:
        """(V, 3) world positions of a module's vertices."""
        m = self.modules[module]
        q = data.qpos[self.qadr[module]]
        return np.column_stack([m.points, np.full(len(m.points), self.z0)]) + q


def mujoco_version() -> str:
    return mujoco.__version__


def topology(params: TopologyParams = TopologyParams()) -> Topology:
    """The project's topology for `params` (the docking model's default module)."""
    t = params
    return build_topology(make_solid(t.solid, t.edge), JigsawCurve(t.edge, A=t.A, C=t.C, theta=t.theta, n=t.n))


def _resample(ring: np.ndarray, spacing) -> np.ndarray:
    """Points along a closed ring with a local spacing spacing(point) (mm)."""
    line = LineString(np.vstack([ring, ring[:1]]))
    s, out, total = 0.0, [], line.length
    while s < total - 1e-9:
        p = line.interpolate(s)
        out.append((p.x, p.y))
        s += spacing(np.array([p.x, p.y]))
    return np.asarray(out)


def _mesh(poly: Polygon, dock: LineString, params: SceneParams) -> tuple[np.ndarray, np.ndarray]:
    ring = np.asarray(poly.exterior.coords)[:-1]
    near = lambda p: dock.distance(Point(p)) < _DOCK_ZONE  # noqa: E731
    pts = _resample(ring, lambda p: params.dock_spacing if near(p) else params.free_spacing)
    seg = np.column_stack([np.arange(len(pts)), (np.arange(len(pts)) + 1) % len(pts)])
    tri = triangle.triangulate({"vertices": pts, "segments": seg}, f"pq28a{params.max_area:g}Y")
    return tri["vertices"], tri["triangles"]


def build_pair(params: SceneParams = SceneParams(), module: int = 0, slot: int = 0) -> Scene:
    """Two modules docked along edge `slot` of topology module `module` and its neighbour.

    The pair is placed with the shared edge's chord on the x axis, its midpoint
    at the origin, module `module` on the y < 0 side.
    """
    topo = topology(params.topology)
    a = topo.modules[module]
    nb, nb_slot = a.neighbours[slot]
    b = topo.modules[nb]
    edge_a = a.edge_points(slot, "planar")
    # The neighbour traverses the shared edge the other way: map its chord onto ours, reversed.
    edge_b = b.edge_points(nb_slot, "planar")
    rb, tb = rigid_fit(edge_b[[-1, 0]], edge_a[[0, -1]])
    # Frame: the chord along +x, the midpoint at the origin, module a below.
    p0, p1 = edge_a[0], edge_a[-1]
    ex = (p1 - p0) / np.linalg.norm(p1 - p0)
    ey = np.array([-ex[1], ex[0]])
    if (a.planar.mean(axis=0) - (p0 + p1) / 2) @ ey > 0:
        ex, ey = -ex, -ey
    basis, origin = np.stack([ex, ey]), (p0 + p1) / 2

    def frame(p):
        return (np.asarray(p) - origin) @ basis.T

    def b_frame(p):
        return frame(np.asarray(p) @ rb.T + tb)

    # The MT curve is odd on the sphere, but each module's azimuthal chart distorts the edge its own
    # way: in the plane the neighbour's edge misses ours by up to tens of mm (measured: 34 mm at the
    # chord ends, 6 mm over the tabs after a best fit). The docked pair therefore shares module a's
    # planar edge: a's tabs and slots are the jigsaw geometry, the neighbour's are their exact complement.
    shared = frame(edge_a)
    start, stop = b.edge_start[nb_slot], (b.edge_start[nb_slot + 1] if nb_slot + 1 < b.n_limbs else len(b.planar))
    ring_b = b_frame(b.planar)
    ring_b = np.vstack([shared[::-1], ring_b[stop:], ring_b[:start]])[:-1] if stop < len(ring_b) or start > 0 \
        else shared[::-1]
    dock = LineString(shared)
    meshes = []
    for mod, mslot, ring, tf in ((a, slot, frame(a.planar), frame), (b, nb_slot, ring_b, b_frame)):
        poly = Polygon(ring).buffer(0).buffer(-params.gap / 2, join_style="mitre")
        if poly.geom_type != "Polygon":
            raise ParameterError("gap", params.gap, "a clearance that keeps each module one piece")
        pts, tris = _mesh(poly, dock, params)
        corners = tf(mod.planar[list(mod.edge_start)])
        meshes.append((mod, mslot, pts, tris, corners))
    positions = []
    modules = []
    tab_masks = [np.zeros(len(m[3]), bool) for m in meshes]
    in_tab = [np.zeros(len(m[2]), bool) for m in meshes]  # vertices of each module's male tabs on this edge
    features = [f for f in a.features if f.slot == slot]
    insides = []
    for feat in features:
        male = 0 if feat.kind == "male" else 1
        pts, tris = meshes[male][2], meshes[male][3]
        # A female slot of module a is exactly the region of the neighbour's male tab.
        outline = Polygon(frame(feat.outline)).buffer(0.3 - params.gap / 2, join_style="mitre")
        insides.append(shapely.contains_xy(outline, pts[:, 0], pts[:, 1]))
        in_tab[male] |= insides[-1]
        cen = pts[tris].mean(axis=1)
        tab_masks[male] |= shapely.contains_xy(outline, cen[:, 0], cen[:, 1])
    for feat, inside in zip(features, insides):
        male = 0 if feat.kind == "male" else 1
        neck_mid, bottom_mid = frame(feat.neck).mean(axis=0), frame(feat.bottom).mean(axis=0)
        # Pull-out: from the male's free end toward its neck (for a slot of a: from its bottom to its opening).
        axis = neck_mid - bottom_mid
        # The slot's frame: the female module's vertices around it, but not those of its own male tabs
        # there, which slip in their slots of the other module (they had made a neighbour's slip read as
        # a quarter of it here).
        fpts = meshes[1 - male][2]
        around = (np.linalg.norm(fpts - (neck_mid + bottom_mid) / 2, axis=1) < _SLOT_FRAME_RADIUS) & ~in_tab[1 - male]
        positions.append(DockPosition(
            name=f"{feat.row}_{feat.k}", k=feat.k, row=feat.row, male=male, tab=np.flatnonzero(inside),
            slot=np.flatnonzero(around), axis=axis / np.linalg.norm(axis),
            lock_height=float(np.linalg.norm(axis)) * MM))
    for i, (mod, mslot, pts, tris, corners) in enumerate(meshes):
        modules.append(ModuleMesh(topology_index=mod.index, points=pts * MM, triangles=tris.astype(int),
                                  corners=corners * MM, docked_slot=mslot, tab_mask=tab_masks[i]))
    return compile_scene(tuple(modules), tuple(sorted(positions, key=lambda p: p.k)), params)


def _flex_xml(name: str, bodies: list[str], tris: np.ndarray, young: float, p: SceneParams, group: int) -> str:
    other = 3 - group
    rgba = ("0.9 0.55 0.2 1", "0.25 0.5 0.9 1")[group - 1]
    return (f'<flex name="{name}" dim="2" radius="{p.radius * MM:g}" rgba="{rgba}" body="{" ".join(bodies)}" '
            f'element="{" ".join(map(str, tris.ravel()))}">'
            f'<contact contype="{group}" conaffinity="{other}" condim="3" friction="{p.flex_friction:g}" '
            f'solref="{p.solref_timeconst:g} {p.solref_dampratio:g}" selfcollide="none"/>'
            f'<elasticity young="{young:g}" poisson="{p.poisson:g}" thickness="{p.thickness * MM:g}" '
            f'damping="{p.damping:g}" elastic2d="both"/></flex>')


def compile_scene(modules: tuple[ModuleMesh, ...], positions: tuple[DockPosition, ...], p: SceneParams,
                  anchored: tuple[np.ndarray, ...] | None = None) -> Scene:
    """MJCF of the modules (one flex each, plus one per module for its male tabs) and the ground; compiled.

    anchored: per module, vertex ids whose mass is multiplied by `ANCHOR_MASS` (a test fixture that
    holds them in place through inertia).
    """
    z0 = p.radius * MM
    bodies, flexes, masses = [], [], []
    for i, m in enumerate(modules):
        area = _areas(m.points, m.triangles)
        vmass = np.zeros(len(m.points))
        np.add.at(vmass, m.triangles.ravel(), np.repeat(area / 3, 3))
        vmass *= p.density * p.thickness * MM
        masses.append(vmass.copy())
        vmass *= p.mass_scale
        if anchored is not None:
            vmass[anchored[i]] *= ANCHOR_MASS
        names = []
        for v, (x, y) in enumerate(m.points):
            n = f"m{i}v{v}"
            names.append(n)
            inertia = 1e-9 * p.mass_scale
            slides = "".join(f'<joint type="slide" axis="{a}"/>' for a in ("1 0 0", "0 1 0", "0 0 1"))
            bodies.append(
                f'<body name="{n}" pos="{x:.7g} {y:.7g} {z0:.7g}">{slides}'
                f'<inertial pos="0 0 0" mass="{vmass[v]:.7g}" diaginertia="{inertia:g} {inertia:g} {inertia:g}"/>'
                '</body>')
        group = i % 2 + 1
        split = m.tab_mask.any() and p.tab_young_scale != 1.0
        parts = [(f"module{i}", m.triangles[~m.tab_mask] if split else m.triangles, p.young)]
        if split:
            parts.append((f"tabs{i}", m.triangles[m.tab_mask], p.young * p.tab_young_scale))
        for name, tris, young in parts:
            used, local = _reindex(tris, names)
            flexes.append(_flex_xml(name, used, local, young, p, group))
    g = 9.81 / p.mass_scale
    xml = f"""<mujoco model="puzzlebot-pair">
<compiler autolimits="true"/>
<option timestep="{p.timestep:g}" gravity="0 0 {-g:g}" integrator="discrete" cone="{p.cone}" impratio="{p.impratio:g}"/>
<size memory="200M"/>
<worldbody>
<geom name="ground" type="plane" size="2 2 0.1" rgba="0.85 0.85 0.8 1" contype="3" conaffinity="3" condim="3"
 priority="1" friction="{p.ground_friction:g}" solref="{p.solref_timeconst:g} {p.solref_dampratio:g}"/>
{chr(10).join(bodies)}
</worldbody>
<deformable>
{chr(10).join(flexes)}
</deformable>
</mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    qadr, dofadr = [], []
    for i, m in enumerate(modules):
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"m{i}v{v}") for v in range(len(m.points))]
        j = model.body_jntadr[ids]
        qadr.append(model.jnt_qposadr[j][:, None] + np.arange(3))
        dofadr.append(model.jnt_dofadr[j][:, None] + np.arange(3))
    return Scene(params=p, model=model, modules=modules, positions=positions, qadr=tuple(qadr),
                 dofadr=tuple(dofadr), z0=z0, vertex_mass=tuple(masses))


def _reindex(tris: np.ndarray, names: list[str]) -> tuple[list[str], np.ndarray]:
    used, inv = np.unique(tris, return_inverse=True)
    return [names[u] for u in used], inv.reshape(tris.shape)


def _areas(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    p = points[tris]
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
