"""The docking mechanism's forward model: design -> FEM solve -> the objective of Eq. 4 and the clearance of Eq. 6.

`simulate` builds the mechanism of a design at a docking position (the male
tab of the topology generator with the lattice inside, `models.mechanism`),
meshes it, fixes the neck line (the rest of the limb is rigid), pulls the
SMA wires' rigid patches together with the smooth-step ramp, and solves the
quasi-static problem with self-contact. `evaluate` wraps it for the
optimizer: plain arguments in, a small dict out, failures as a status.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import shapely

import fem
from fem.contact import BarrierContact, barrier_stiffness
from models.errors import ParameterError
from models.lattice import Design, DesignError, LatticeSpec, check_design
from models.mechanism import Mechanism, MechanismParams, TopologyParams, build_mechanism, reentrant_corners
from models.sma import SMAParams, wire_forces

REVISION = 5
"""The forward model's revision, named in an optimisation's run log so that a resume does not mix two
models in one search: raised whenever a change moves the objectives. 1: contact on the corner chords;
2: contact through the mid nodes; 3: the wires' patch ends vertices of every mesh (all 2026-12-18);
4: friction's slip measured from the start of each load step, not from where each contact began
(2026-12-20); 5: friction's slip carried from step to step, return-mapped to its slip length, and a
contact formed within a step slipping from where it formed (2026-12-21, `fem.contact.Friction`). Not
raised for a change of the arithmetic's last bits, which moves a snapped objective as much as another
machine does (the closed-form element inverses of 2026-12-21, docs/docking.md)."""

_NODE_TOL = 1e-6  # mm: a node this close to a line lies on it
_MAP_TOL = 1e-6  # mm: a node of one mesh this close outside another lies on its boundary


@dataclass(frozen=True)
class DockingParams:
    """Everything the forward model needs besides the design and the position."""

    mechanism: MechanismParams = field(default_factory=MechanismParams)
    sma: SMAParams = field(default_factory=SMAParams)
    current: float = 0.5
    """Supply current shared by the parallel wires, A."""
    wire_gains: tuple[float, ...] | None = None
    """Per-wire force factors (1 = nominal): unequal wires, e.g. inconsistent lengths."""
    thickness: float = 10.0
    """Out-of-plane thickness of the plane-stress model, mm (the module's thickness; not in the paper)."""
    material: object = field(default_factory=fem.NeoHookean)
    """Dragon Skin 10, incompressible Neo-Hookean in plane stress, by default."""
    mesh_size: float = 0.8
    """Target element edge length, mm (the 0.95 mm beams and the 0.1 mm bevels of the void tips refine
    it locally: 14k DOFs at 0.8 mm, 43k at 0.4)."""
    element_order: int = 2
    """1: linear triangles; 2: quadratic (6-node) triangles, the default. The lattice deforms by beam
    bending, which linear triangles resolve only with many elements across a 0.95 mm beam: on a
    cantilever of 20 x 1 mm they reach 65 / 88 / 96 % of the Timoshenko deflection with 2 / 4 / 8
    elements across, quadratic ones 99 / 99.6 % with 1 / 2 (tests/fem/test_quadratic.py)."""
    corner_size: float | None = None
    """Grade the mesh towards the singular points, the re-entrant corners and the wires' patch ends: the
    element size there, as a fraction of `mesh_size`, growing by `corner_growth` mm per mm away from them.
    None: uniform. A quarter (0.25) gives 2.8 times the DOFs at 0.8 mm, and its ramp takes the uniform upper
    design at 0.5 A into the state that uniform meshes reach at 0.3 mm; both states are equilibria of every
    mesh, and the path through the snap picks one (docs/docking.md)."""
    corner_growth: float = 0.3
    """Growth of the graded element size away from the singular points, mm per mm."""
    contact: bool = True
    """Self-contact of every boundary (IPC barrier)."""
    dhat: float | None = 0.05
    """Barrier distance, mm. Fixed rather than derived from the mesh, so that refining the mesh
    does not also change the contact model (with a mesh-derived dhat the objective moved 5-8 % more);
    None picks it from the mesh (half the closest rest gap)."""
    contact_scale: float = 0.1
    """Barrier stiffness as a multiple of mu x thickness / dhat^2 (0.1 needed the fewest Newton
    iterations on collapsing lattices; the barrier is a numerical device, so its stiffness is not physics)."""
    contact_mid_nodes: bool = True
    """Quadratic elements: contact on the polyline through every boundary node, two segments per curved side
    (`BarrierContact.from_mesh(mid_nodes=True)`). False: on the corner chords, which the curved sides of
    bent beams cross by up to 0.34 mm at 0.8 mm, so that touching beams sink into each other (docs/docking.md)."""
    friction: float = 1.0
    """Self-contact friction coefficient, the paper's (Table II); 0 = frictionless."""
    slip_length: float | None = None
    """The friction's stick, mm, as Abaqus' ELASTIC SLIP: a contact resists with up to mu lambda after
    slipping this far (`fem.BarrierContact(slip_eps=)`). None: 0.01 `dhat`, 0.5 um at the default 0.05 mm.
    It is a regularisation, not a material property. 8 times the default (0.004 mm, Abaqus' default for a
    0.8 mm contact face) took 30 % fewer Newton iterations on the uniform upper design at 0.5 A and moved
    its objective by 0.2 %, but the lower's by 2.2 %, another draw of its crushed state; it did not make
    either converge with the mesh (docs/docking.md)."""
    steps: int = 10
    """Load steps of the smooth-step ramp. With friction they are part of the resolution: the friction is
    lagged at each step's converged state, and the uniform upper design at 0.5 A gives 12.011 / 11.949 / 11.801
    mm^2 at 10 / 20 / 40 steps on the 0.8 mm mesh. More steps do not make the objective converge with the mesh:
    halving the element size changes it by 3.7 / 0.24 / 2.4 %, and at 20 steps the 0.2 mm mesh gave 12.76
    (revision 4, with other last bits of the arithmetic, docs/docking.md). The lower's 0.62 % at 20 steps
    is one draw: there a millionth of the current moves its 0.8 mm objective by 5.5 %."""
    stabilize: bool = True
    """Reach a load step Newton cannot converge (the lattice snapping through) by viscous continuation
    (`fem.SolverOptions.stabilize`)."""
    load: str = "sma"
    """'sma': the wires' tension on rigid patches; 'distributed': the same total force as a uniform
    inward traction on the tab's two sides (docked operation, for comparison)."""

    def __post_init__(self):
        for name in ("current",):
            if not getattr(self, name) >= 0:
                raise ParameterError(name, getattr(self, name), "[0, inf) A")
        if self.element_order not in (1, 2):
            raise ParameterError("element_order", self.element_order, "1 or 2")
        for name in ("thickness", "mesh_size", "contact_scale", "corner_growth"):
            if not getattr(self, name) > 0:
                raise ParameterError(name, getattr(self, name), "(0, inf)")
        if self.corner_size is not None and not 0 < self.corner_size <= 1:
            raise ParameterError("corner_size", self.corner_size, "(0, 1] or None")
        if self.load not in ("sma", "distributed"):
            raise ParameterError("load", self.load, "'sma' or 'distributed'")
        if self.friction < 0:
            raise ParameterError("friction", self.friction, "[0, inf)")
        if self.slip_length is not None and not self.slip_length > 0:
            raise ParameterError("slip_length", self.slip_length, "(0, inf) mm or None")
        if isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)) or self.steps < 1:
            raise ParameterError("steps", self.steps, "an integer in [1, inf)")


def coarse(params: DockingParams = DockingParams()) -> DockingParams:
    """`params` at smoke-test size: linear triangles at 0.8 mm (4k DOFs, about a second).

    For the test suite, `--smoke` examples and `demo --quick`; not for results: linear triangles are
    stiff in the lattice's beam bending (the uniform upper design's side markers move 30-50 % less than
    with the default quadratic elements).
    """
    return replace(params, mesh_size=0.8, element_order=1)


@dataclass(frozen=True, eq=False)
class Simulation:
    """One solved docking position: the geometry, the mesh, the FEM result and what Eq. 4 and 6 take from it."""

    mechanism: Mechanism
    mesh: fem.Mesh
    result: fem.Result
    forces: np.ndarray
    """Tension of each wire at full load, N."""
    marker_u: np.ndarray
    """(6, 2) displacement of the Eq. 4 interface points at the last converged state, mm."""
    tip_inward: np.ndarray
    """Inward x-displacement of the left and right corners of the free end, mm."""
    max_width: float
    """Largest width across the deformed tab, mm."""
    seconds: dict

    @property
    def objective(self) -> float:
        """Eq. 4: sum over the interface points of (u_des - u_x)^2, mm^2."""
        return objective(self.marker_u[:, 0], self.mechanism.u_des)

    @property
    def clearance(self) -> float:
        """Eq. 6, with the neighbouring tabs deforming as this one (see `pair_clearances` for the pair)."""
        adjacent = self.tip_inward.sum() if self.mechanism.tab.position == "upper" else self.tip_inward[1]
        return self.mechanism.tab.female_neck_width + adjacent - self.max_width


def objective(u_x: np.ndarray, u_des: np.ndarray) -> float:
    """Eq. 4: sum of squared differences between desired and computed x-displacements, mm^2."""
    return float(np.sum((np.asarray(u_des) - np.asarray(u_x)) ** 2))


def pair_clearances(upper: Simulation, lower: Simulation) -> dict[str, float]:
    """Eq. 6 for the two docks of a shared edge, w_def = w_undef + the adjacent tabs' inward corner motion.

    The lower female slot lies between a lower male (its right corner) and an
    upper male (its left corner); the upper female slot between an upper male
    (its right corner) and the edge's rigid end piece.
    """
    up_w = upper.mechanism.tab.female_neck_width + lower.tip_inward[1] + upper.tip_inward[0]
    low_w = lower.mechanism.tab.female_neck_width + upper.tip_inward[1]
    return {"upper_into_lower_mm": up_w - upper.max_width, "lower_into_upper_mm": low_w - lower.max_width}


def mesh_mechanism(mech: Mechanism, size: float, order: int = DockingParams.element_order,
                   corner_size: float | None = None, corner_growth: float = DockingParams.corner_growth) -> fem.Mesh:
    """Mesh the mechanism and name its parts: neck, the wires' patches, lattice and shell, exterior.

    corner_size, corner_growth: `DockingParams`' grading towards the singular points (None: uniform).
    """
    size_at = None
    if corner_size is not None:
        singular = shapely.MultiPoint(np.concatenate([reentrant_corners(mech.region), mech.patch_ends]))
        size_at = lambda p: (corner_size * size  # noqa: E731
                             + corner_growth * shapely.distance(singular, shapely.points(p)))
    mesh = fem.mesh_polygon(mech.region, size, size_at=size_at)
    if order == 2:
        mesh = mesh.quadratic()
    pts = shapely.points(mesh.points)
    bnd = mesh.nodes("boundary")
    on = lambda geom: bnd[shapely.distance(geom, pts[bnd]) < _NODE_TOL]  # noqa: E731
    nodes = {"neck": on(shapely.LineString(mech.tab.neck)), "exterior": on(mech.region.exterior)}
    for i, (a, b) in enumerate(mech.patches):
        nodes[f"wire{i}_left"], nodes[f"wire{i}_right"] = on(a), on(b)
    for side in ("left", "right"):
        nodes[f"side_{side}"] = on(shapely.LineString(mech.tab.side(side)))
    for name, idx in nodes.items():
        if len(idx) < 2:
            raise ParameterError("mesh_size", size, "a size that puts two or more nodes on every patch",
                                 why=f"node set {name!r} has {len(idx)} node(s)")
    cen = mesh.points[mesh.corners].mean(axis=1)
    in_box = shapely.contains_xy(mech.lattice_box, cen[:, 0], cen[:, 1])
    return mesh.with_sets(nodes, {"lattice": np.flatnonzero(in_box), "shell": np.flatnonzero(~in_box)})


def _loads(mech: Mechanism, mesh: fem.Mesh, params: DockingParams, forces: np.ndarray, ramp="smooth") -> list:
    """The neck held, and the wires' `forces` (or the same total spread over the sides) through `ramp`."""
    loads = [fem.Fixed(mesh.nodes("neck"))]
    if params.load == "sma":
        loads += [fem.SMAWire(mesh.nodes(f"wire{i}_left"), mesh.nodes(f"wire{i}_right"), float(f), ramp=ramp)
                  for i, f in enumerate(forces)]
    else:
        # The same total inward force on each side, spread uniformly over the side (MPa on length x thickness).
        for side, sign in (("left", 1.0), ("right", -1.0)):
            length = shapely.LineString(mech.tab.side(side)).length
            traction = sign * forces.sum() / (length * params.thickness)
            loads.append(fem.EdgeTraction(mesh.nodes(f"side_{side}"), (traction, 0.0), ramp=ramp))
    return loads


def _interpolate(mesh: fem.Mesh, field_: np.ndarray, points: np.ndarray) -> np.ndarray:
    """A nodal field at points of the reference mesh (the elements' shape functions); outside points raise."""
    try:
        return fem.interpolate(mesh, field_, points)
    except fem.MeshError as err:
        raise ParameterError("markers", np.asarray(points).tolist(), "points inside the mesh", why=str(err)) from None


def contact_potentials(mesh: fem.Mesh, params: DockingParams) -> list:
    """The self-contact barrier of `params` on the mesh's boundary ([] without contact)."""
    if not params.contact:
        return []
    # Its dhat: half the median edge, capped at half the closest rest gap.
    auto = BarrierContact.from_mesh(mesh, mid_nodes=params.contact_mid_nodes)
    # A design with a rest gap narrower than the barrier (a sharp void tip) gets the mesh's own dhat.
    dhat = auto.dhat if params.dhat is None or 2 * auto.dhat < params.dhat else params.dhat
    kappa = barrier_stiffness(params.material.mu, dhat, params.thickness, params.contact_scale)
    return [BarrierContact.from_mesh(mesh, dhat=dhat, kappa=kappa, friction=params.friction,
                                     slip_eps=params.slip_length, mid_nodes=params.contact_mid_nodes)]


def _check_same_case(name: str, sim: Simulation, design: Design, position: str) -> None:
    """Raise ParameterError naming `name` unless `sim` solved `design` at `position`."""
    if (str(sim.mechanism.design), sim.mechanism.tab.position) != (str(design), position):
        raise ParameterError(name, f"{sim.mechanism.tab.position} {sim.mechanism.design}",
                             f"a simulation of {position} {design}")


def simulate(design: Design, position: str, params: DockingParams = DockingParams(),
             start: Simulation | None = None, max_seconds: float | None = None) -> Simulation:
    """Solve one docking position. Bad input raises (DesignError, ParameterError); a failed solve does not.

    start: a solved simulation of the same design and position, e.g. on another mesh. Its last state
    is mapped onto this mesh (`fem.transfer`) and brought to the equilibrium next to it at its load, by a
    tether released in steps (`fem.solve(initial=...)`, as Abaqus' *MAP SOLUTION), and the ramp goes on
    from there to full load. Friction's slip history is not carried over: contacts start stuck where
    the mapped state puts them. Where the lattice has snapped through a cascade the equilibrium next to
    the mapped state may lie far from it: from the uniform lower design's state at 0.5 A on the default
    0.8 mm mesh, meshes of 0.78 and 0.82 mm move by up to 1 mm and land 10-12 % higher (docs/docking.md).

    max_seconds: wall-clock budget of the whole simulation, s (None: none); past it the solve stops
    with `result.reason` "time budget" (`fem.SolverOptions.max_seconds`).
    """
    t0 = time.perf_counter()
    _check_budget(max_seconds)
    check_design(design, params.mechanism.lattice)
    mech = build_mechanism(design, position, params.mechanism)
    mesh = mesh_mechanism(mech, params.mesh_size, params.element_order, params.corner_size, params.corner_growth)
    t_mesh = time.perf_counter() - t0
    forces = wire_forces(params.current, mech.wire_lengths, params.sma, params.wire_gains)
    model = fem.ElasticModel(mesh, params.material, thickness=params.thickness)
    potentials = contact_potentials(mesh, params)
    initial = None
    if start is not None:
        _check_same_case("start", start, design, position)
        initial = (float(start.result.times[-1]),
                   fem.transfer(start.mesh, start.result.displacement, mesh.points, _MAP_TOL))
    t1 = time.perf_counter()
    budget = None if max_seconds is None else max(max_seconds - (t1 - t0), _NO_TIME)
    result = fem.solve(model, _loads(mech, mesh, params, forces), potentials,
                       fem.SolverOptions(steps=params.steps, stabilize=params.stabilize, max_seconds=budget), initial)
    t_solve = time.perf_counter() - t1
    u = result.displacement
    left, right = (int(np.argmin(np.linalg.norm(mesh.points - c, axis=1))) for c in mech.tab.tip)
    ext = mesh.nodes("exterior")
    x_def = mesh.points[ext, 0] + u[ext, 0]
    return Simulation(mechanism=mech, mesh=mesh, result=result, forces=forces,
                      marker_u=_interpolate(mesh, u, mech.markers),
                      tip_inward=np.array([u[left, 0], -u[right, 0]]), max_width=float(np.ptp(x_def)),
                      seconds={"mesh": t_mesh, "solve": t_solve, "total": time.perf_counter() - t0})


def model_record(params: DockingParams) -> dict:
    """Every option of the forward model, JSON-ready, by `DockingParams` field (units in their docs), with the
    model's `REVISION` and the material's class: what a result file needs to be re-run (`params_from_record`)."""
    return {"revision": REVISION, "material_model": type(params.material).__name__} | asdict(params)


def params_from_record(record: dict) -> DockingParams:
    """The `DockingParams` of a `model_record` (e.g. read back from `simulate`'s JSON, `"model"`).

    A record of another model revision is refused: its options would not give its numbers here.
    """
    r = _tuples(record)
    if r.get("revision") != REVISION:
        raise ParameterError("revision", r.get("revision"), f"{REVISION}, this model's (models.docking.REVISION)")
    try:
        mech = dict(r["mechanism"])
        mechanism = MechanismParams(topology=TopologyParams(**mech.pop("topology")),
                                    lattice=LatticeSpec(**mech.pop("lattice")), **mech)
        material = getattr(fem, r["material_model"])(**r["material"])
        rest = {k: v for k, v in r.items() if k not in ("revision", "material_model", "mechanism", "sma", "material")}
        return DockingParams(mechanism=mechanism, sma=SMAParams(**r["sma"]), material=material, **rest)
    except (KeyError, TypeError, AttributeError) as err:
        raise ParameterError("record", f"{err.__class__.__name__}: {err}", "a dict written by model_record") from None


def _tuples(value):
    """JSON's lists back into the tuples of the parameter dataclasses, at every depth."""
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def summary(sim: Simulation) -> dict:
    """The numbers of one simulation, JSON-ready. Those of the last load step (objective, clearance, tab
    width, tip and markers) are None when the solve did not reach it: the last converged step is another
    load (`final_load_fraction`), and its clearance read as the design's would mislead."""
    r = sim.result

    def reached(value):
        return value if r.converged else None

    return {
        "position": sim.mechanism.tab.position,
        "design": str(sim.mechanism.design),
        "objective": reached(sim.objective),
        "clearance_mm": reached(sim.clearance),
        "max_tab_width_mm": reached(sim.max_width),
        "undeformed_tab_width_mm": float(np.ptp(sim.mechanism.tab.outline[:, 0])),
        "female_neck_width_mm": sim.mechanism.tab.female_neck_width,
        "tip_inward_mm": reached(sim.tip_inward),
        "marker_u_mm": reached(sim.marker_u),
        "u_des_mm": sim.mechanism.u_des,
        "wire_forces_n": sim.forces,
        "wire_lengths_mm": sim.mechanism.wire_lengths,
        "converged": bool(r.converged),
        "status": "ok" if r.converged else f"failed: {r.reason} at t = {r.failed_time}",
        "final_load_fraction": float(r.times[-1]),
        "newton_iterations": r.newton_iterations,
        # Load steps reached by continuation: the lattice snapped through there. Past one the objective
        # still converges with the mesh; through a cascade of them (the uniform lower design at 0.5 A) each
        # mesh lands in its own crushed state, +-4 % apart (docs/docking.md).
        "snap_throughs": int(r.stats["stabilized_steps"]),
        # The smallest det F anywhere in the last state. The solver rejects det F <= 0 at quadrature points
        # only; the default crushed states dip to -0.004 along a few sides (docs/docking.md).
        "min_det_f": float(fem.min_jacobian(sim.mesh, r.positions).min()),
        "dofs": 2 * sim.mesh.n_nodes,
        "seconds": sim.seconds["total"],
        "timings": sim.seconds,
    }


def mesh_spread(design: Design, position: str, params: DockingParams = DockingParams(),
                factors: tuple[float, ...] = (0.975, 1.0, 1.025), solved: Simulation | None = None) -> dict:
    """How much of an objective the mesh decides: the design solved at `factors` x the element size.

    Away from an instability the objective is smooth in the element size (uniform lower design at 0.3 A:
    40.976 / 40.980 / 40.993 mm^2 at 0.78 / 0.80 / 0.82 mm, spread 0.04 %). Where the lattice has snapped
    through, each mesh may land in its own crushed state (uniform upper at 0.5 A, revision 4: 12.030 / 12.031
    / 12.014, 0.14 %; lower: 16.740 / 16.767 / 16.719, 0.28 %), and two designs whose objectives differ by less than the
    spread are not ranked by the model (docs/docking.md).
    solved: the simulation at `params` if there is one already (it is not solved again).
    Returns the element sizes, their objectives (None for a failed solve), the relative spread,
    (max - min) / the objective at `params`, `marker_spread` against the solve at `params`, mm, and the
    `states` the solves reached (indices; each None unless every solve converged).
    """
    if not factors or any(not f > 0 for f in factors) or 1.0 not in factors:
        raise ParameterError("factors", factors, "positive element-size factors that include 1.0")
    sizes = [f * params.mesh_size for f in factors]
    objectives, spreads = _spread(design, position, [replace(params, mesh_size=s) for s in sizes],
                                  factors.index(1.0), solved)
    return {"mesh_sizes_mm": sizes, "objectives": objectives, **spreads}


def current_spread(design: Design, position: str, params: DockingParams = DockingParams(),
                   changes: tuple[float, ...] = (-1e-6, 0.0, 1e-6), solved: Simulation | None = None) -> dict:
    """How much of an objective the solver's path decides: the design solved at the current x (1 + `changes`).

    A millionth of the current moves a smooth objective by about a millionth (uniform lower design at
    0.3 A; upper at 0.5 A, 6e-6). Past the lower's cascade it can move it by percents (lower at 0.5 A:
    16.561 / 16.749 / 16.778 mm^2 at -1e-6 / 0 / +1e-6, 1.3 %; with revision 4's friction 1.4 %, and with its
    earlier bits 1.9 %, 0.67 % and 0.64 %, docs/docking.md): the change flips one of the solver's discrete
    choices (whether Newton takes a load step or the continuation does), and the collapse lands in another
    crushed state. Such an objective is one sample of a spread that no finer mesh removes; its mean over
    samples converges where single solves do not (`sampled`; docs/docking.md).
    solved: the simulation at `params` if there is one already (it is not solved again).
    Returns the currents, their objectives (None for a failed solve), the relative spread,
    (max - min) / the objective at `params`, `marker_spread` against the solve at `params`, mm, and the
    `states` the solves reached (indices; each None unless every solve converged).
    """
    if not changes or 0.0 not in changes or any(not -0.5 < c < 0.5 for c in changes):
        raise ParameterError("changes", changes, "relative current changes in (-0.5, 0.5) that include 0.0")
    currents = [params.current * (1.0 + c) for c in changes]
    objectives, spreads = _spread(design, position, [replace(params, current=c) for c in currents],
                                  changes.index(0.0), solved)
    return {"currents_a": currents, "objectives": objectives, **spreads}


WIRE_TOLERANCE = 0.3
"""mm: how far `wire_spread` moves each wire anchor along the tab's side. A 0.3 mm move of one anchor of
the upper wire picks which way the uniform upper design's top sways at 0.5 A on every mesh tried, 0.1 mm
does not (docs/docking.md): about the play of a wire in a moulded channel."""


def wire_spread(design: Design, position: str, params: DockingParams = DockingParams(),
                offset: float = WIRE_TOLERANCE, solved: Simulation | None = None) -> dict:
    """How much of an objective the wires' placement decides: the design solved with level wires (at
    `params`' offsets) and with each anchor of each wire moved by -/+ `offset` mm along the side, one at
    a time (1 + 4 x wires solves).

    The paper traced a reversed buckling of its upper specimens' top edge to wires out of their channels.
    The uniform upper design at 0.5 A on the default mesh (revision 4): 12.031 level; 11.92-12.48 for the lower wire's
    four moves; 14.44 with the upper wire's left anchor 0.3 mm up, where the top swayed the other way
    (1.3-1.8 mm at the top markers), 11.93-12.78 for its other three: a spread of 21 %, 0.78 mm at the
    markers, two states. Below the snap the objective is smooth in the offsets, and still moves by
    percents (lower at 0.3 A: 12.4 %, 0.13 mm at the markers).
    solved: the simulation at `params` if there is one already (it is not solved again).
    Returns the offsets of each solve ((wires, 2) mm, level first), their objectives (None for a failed
    solve), the relative spread, (max - min) / the level objective, `marker_spread` against the level
    solve, mm, and the `states` the solves reached (indices; each None unless every solve converged).
    """
    offsets, variants = wire_variants(params, offset)
    objectives, spreads = _spread(design, position, variants, 0, solved)
    return {"wire_offsets_mm": offsets, "objectives": objectives, **spreads}


def wire_variants(params: DockingParams, offset: float = WIRE_TOLERANCE) -> tuple[list, list[DockingParams]]:
    """`params` itself, then with each anchor of each wire moved by -/+ `offset` mm along the side, one at a
    time (wire by wire, left then right): the offsets ((wires, 2) mm, as lists) and the parameters."""
    if not 0 < offset < 5:
        raise ParameterError("offset", offset, "(0, 5) mm")
    mech = params.mechanism
    base = mech.anchor_offsets
    offsets = [base]
    for wire in range(len(base)):
        for side in (0, 1):
            for sign in (-1.0, 1.0):
                moved = base.copy()
                moved[wire, side] += sign * offset
                offsets.append(moved)
    variants = [params] + [replace(params, mechanism=replace(mech, wire_offsets=o.tolist())) for o in offsets[1:]]
    return [o.tolist() for o in offsets], variants


def _solve_variants(design: Design, position: str, variants: list, default: int,
                    solved: Simulation | None, deadline: float | None = None) -> list[Simulation]:
    """The design solved under each of `variants` (params); `solved` stands in for the one at index `default`.
    deadline: a `time.perf_counter()` value the solves share as their budget (None: none)."""
    if solved is not None:
        _check_same_case("solved", solved, design, position)

    def left():
        return None if deadline is None else max(deadline - time.perf_counter(), _NO_TIME)

    return [solved if i == default and solved is not None else simulate(design, position, params, max_seconds=left())
            for i, params in enumerate(variants)]


# The budget given to a solve whose share of the time is used up: it stops at its first iteration.
_NO_TIME = 1e-9


def _check_budget(max_seconds) -> None:
    if max_seconds is not None and not max_seconds > 0:
        raise ParameterError("max_seconds", max_seconds, "None or (0, inf) s")


def _spread(design: Design, position: str, variants: list, default: int, solved: Simulation | None):
    """Objectives of the design under each of `variants` (see `_solve_variants`), and a dict of their
    (max - min) / the default's objective, the spread at the markers (`marker_spread`) and the `states`
    the variants reached (each None unless every solve converged)."""
    sims = _solve_variants(design, position, variants, default, solved)
    objectives = [sim.objective if sim.result.converged else None for sim in sims]
    if any(o is None for o in objectives):
        return objectives, {"relative_spread": None, "marker_spread_mm": None, "states": None}
    return objectives, {"relative_spread": (max(objectives) - min(objectives)) / objectives[default],
                        "marker_spread_mm": marker_spread(sims, default),
                        "states": states([sim.marker_u for sim in sims])}


def marker_spread(sims: list[Simulation], default: int = 0) -> float:
    """The largest mean distance, over the six interface points, between a simulation's displacement there
    and that of `sims[default]`, mm: the paper's model-against-specimen measure (0.2949 mm), applied to
    solves of one design. Eq. 4 squares residuals of 1-2 mm, so it moves by percents where the
    markers move by hundredths of a millimetre (docs/docking.md)."""
    return max(_marker_distance(sim.marker_u, sims[default].marker_u) for sim in sims)


def _marker_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over the markers of the distance between two (6, 2) marker displacements, mm."""
    return float(np.linalg.norm(np.reshape(a, (-1, 2)) - np.reshape(b, (-1, 2)), axis=1).mean())


STATE_SEPARATION = 0.5 * 0.2949
"""mm: solves of one design whose markers lie farther apart than this (a mean over the six) reached
different states (`states`). It is half the paper's model-against-specimen error, so a measurement of a
specimen could tell the states apart."""


def states(markers, separation: float = STATE_SEPARATION) -> list[list[int]]:
    """Group solves of one design by the state they reached: (s, 6, 2) marker displacements, mm.

    Single linkage on `marker_spread`'s measure: two solves are in one state when a chain of solves
    joins them with no step longer than `separation`. With contact on the corner chords the best design
    of a demo optimisation of the upper position reached two states on meshes of 0.4-0.9 mm, 0.64 mm
    apart: its top edge buckled one way or the other (docs/docking.md). Returns the indices of each
    state, the most frequent state first.
    """
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import pdist

    m = np.asarray(markers, dtype=np.float64)
    if m.ndim != 3 or m.shape[1:] != (6, 2) or len(m) == 0:
        raise ParameterError("markers", m.shape, "an array of shape (solves >= 1, 6, 2): marker displacements, mm")
    if not separation > 0:
        raise ParameterError("separation", separation, "(0, inf) mm")
    if len(m) == 1:
        return [[0]]
    labels = fcluster(linkage(pdist(m.reshape(len(m), -1), _marker_distance), "single"), separation,
                      criterion="distance")
    groups = [np.flatnonzero(labels == k).tolist() for k in np.unique(labels)]
    return sorted(groups, key=lambda g: (-len(g), g[0]))


CURRENT_TOLERANCE = 1e-3
"""Relative half-width of the supply current's uncertainty that `sampled` draws from: 0.1 %, a bench
supply's setting and ripple. Past a snap-through 1e-7 of the current already flips the solver's path
(docs/docking.md), so the samples land in the crushed states the path can reach."""


def check_samples(samples) -> int:
    """`samples` as an int if it is a valid count of solves for `sampled`, else ParameterError naming it."""
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ParameterError("samples", samples, "an integer in [1, inf)")
    return int(samples)


def current_changes(samples: int, tolerance: float = CURRENT_TOLERANCE, seed: int = 0) -> np.ndarray:
    """Relative current changes of a sampled objective: 0 (the nominal current), then `samples` - 1 draws
    from U(-tolerance, tolerance) with `seed`. They do not depend on the design, so that every design of
    an optimisation is solved at the same currents."""
    samples = check_samples(samples)
    if not 0 < tolerance < 0.5:
        raise ParameterError("tolerance", tolerance, "(0, 0.5), relative to the current")
    rng = np.random.default_rng(seed)
    return np.concatenate([[0.0], rng.uniform(-tolerance, tolerance, samples - 1)])


def sampled(design: Design, position: str, params: DockingParams = DockingParams(), samples: int = 8,
            tolerance: float = CURRENT_TOLERANCE, seed: int = 0, solved: Simulation | None = None,
            max_seconds: float | None = None) -> dict:
    """The design's numbers as means over a supply current known to +-`tolerance`, `samples` solves.

    Where the lattice snaps through a cascade, one solve is one draw from the crushed states its path can
    reach (uniform lower design at 0.5 A: 16.39 to 16.81 mm^2 over 8 currents on the 0.8 mm mesh, 15.40 to
    17.53 over 5 at 0.4 mm), and the mean over draws converges with the mesh where one solve does not
    (16.69 +- 0.05 at 0.8 mm, 16.45 +- 0.41 at 0.4 mm: 1.4 %, within the standard error; single solves
    16.75 / 17.29, 3.2 %; with revision 4's friction 1.1 % and 2.9 %; docs/docking.md). The upper's mean
    moves by 2.8 % (12.011 +- 0.007 / 12.35 +- 0.04; revision 4 2.5 %): a mesh error, not a draw. Short of
    any snap the mean is the nominal objective to within the current's small effect. The currents are
    `params.current` x (1 + `current_changes(samples, tolerance, seed)`); the first is the nominal one,
    for which `solved` stands in if given.
    Returns `summary` of the nominal solve with 'objective', 'clearance_mm' and 'max_tab_width_mm'
    replaced by their means and 'seconds' by the sum over the samples, plus 'objective_sem' (the standard
    error of the mean; None for one sample), 'nominal_objective', 'objective_samples', 'currents_a',
    'marker_spread_mm' (the samples' `marker_spread` from the nominal one) and 'states' (`states` of the
    samples: their indices, share and mean objective, the most frequent first).
    A sample that fails fails the whole evaluation (status and objective None): the mean of the others
    would lean toward the currents that converge. max_seconds: the budget of all the samples' solves
    together (see `simulate`).
    """
    _check_budget(max_seconds)
    deadline = None if max_seconds is None else time.perf_counter() + max_seconds
    changes = current_changes(samples, tolerance, seed)
    currents = [float(params.current * (1.0 + d)) for d in changes]
    sims = _solve_variants(design, position, [replace(params, current=c) for c in currents], 0, solved, deadline)
    out = summary(sims[0])
    objectives = [sim.objective if sim.result.converged else None for sim in sims]
    out.update({"samples": len(sims), "currents_a": currents, "objective_samples": objectives,
                "nominal_objective": objectives[0], "seconds": float(sum(sim.seconds["total"] for sim in sims))})
    failed = [(c, sim) for c, sim in zip(currents, sims) if not sim.result.converged]
    if failed:
        c, sim = failed[0]
        out.update({"objective": None, "objective_sem": None, "converged": False,
                    "status": f"failed: {len(failed)} of {len(sims)} samples, first at {c:.9g} A: "
                              f"{sim.result.reason} at t = {sim.result.failed_time}"})
        return out
    values = np.array(objectives)
    groups = states([sim.marker_u for sim in sims])
    out.update({"marker_spread_mm": marker_spread(sims),
                "states": [{"samples": g, "share": len(g) / len(sims), "objective": float(values[g].mean())}
                           for g in groups],
                "objective": float(values.mean()),
                "objective_sem": float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else None,
                "clearance_mm": float(np.mean([sim.clearance for sim in sims])),
                "max_tab_width_mm": float(np.mean([sim.max_width for sim in sims]))})
    return out


def evaluate(x, position: str, params: DockingParams | None = None, samples: int = 1, seed: int = 0,
             max_seconds: float | None = None) -> dict:
    """Objective of a design vector [h1, h2, h3, w1..w5] (mm) at a position, for the optimizer.

    samples: 1 solves at the nominal current; more returns `sampled`'s means (over the current known to
    0.1 %, the same `seed`ed currents for every design): for ranking designs where the lattice snaps
    through (docs/docking.md).
    Returns a dict with 'objective' (None when the solve failed), 'status'
    ('ok', 'failed: <reason>' or 'invalid: <constraint>'), 'clearance_mm' and timings.
    Never raises for an infeasible design or a failed solve.
    max_seconds: the evaluation's wall-clock budget (see `simulate`): an optimizer that stops waiting at
    its timeout passes it, so that the solve it gave up on stops too ('failed: time budget ...').
    """
    params = params or DockingParams()
    check_samples(samples)  # a bad sample count is the caller's error, not the design's
    try:
        design = Design.from_vector(x, params.mechanism.lattice)
        if samples > 1:
            return sampled(design, position, params, samples, seed=seed, max_seconds=max_seconds)
        return summary(simulate(design, position, params, max_seconds=max_seconds))
    except DesignError as exc:
        return {"objective": None, "status": f"invalid: {exc}", "converged": False}
