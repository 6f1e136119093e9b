"""The docking markers as a calibration model: effects applied to the forward model, cached solves, synthetic data.

`DockingMarkerModel` is one "model" of `models.calibration`: a callable from
effect parameters ("effect.param" -> value) to the predicted marker
displacements of a measurement (levels x markers x (x, y), mm), with the
measurement's noise. Physical effects change the FEM problem (geometry,
wire forces, material, extra loads); measurement effects (the camera) act on
the predicted displacements only, so they cost no solve.

The forward model is `models.docking`'s, rebuilt here from its public pieces
because some effects need hooks `simulate` does not have (gravity, substrate
friction, an extra load): `build_mechanism`, `mesh_mechanism`, its loads, the
contact barrier and `fem.solve`. One addition: PATCH_VERTICES points evenly
between the ends of each wire's rigid patch (which `build_mechanism` already
makes vertices, so that a patch covers exactly its length whatever the mesh)
are inserted as vertices of the outline before meshing, so the mesh at the
patch moves with it, and a shifted wire moves its load continuously instead of
by whole elements.

A measurement's current levels are one load path, in their order (`fem.Path`):
the substrate friction has history, so a level read on the way down differs
from the same level on the way up.

Solves are cached per process (`_solve`), keyed by everything that defines
them; the displacement fields are kept, so new marker places cost an
interpolation only.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
import shapely

import fem
from models.docking import DockingParams, _interpolate, _loads, contact_potentials, mesh_mechanism
from models.effects import PARAMS, REGISTRY, check_values, read_config
from models.errors import ParameterError, check_range
from models.lattice import Design
from models.measurement import Measurement, ScaleBar
from models.mechanism import build_mechanism, outline_through
from models.sma import wire_forces

G = 9810.0  # mm/s^2
PLANE_STRAIN_NU = 0.45  # Poisson's ratio of the compressible law the plane-strain effect switches to
FRICTION_SLIP = 0.01  # mm: slip below which substrate friction is a smooth stick
MODEL_MESH = 1.0  # mm: the calibration model's default element size (quadratic: 1-1.5 s per solve)
MODEL_ORDER = 2  # quadratic triangles: linear ones lock in the lattice's beam bending, and moved the markers
# a third less under gravity at 0.8 mm (0.022 against 0.070 mm) while their own error did not fall with h
# (0.013-0.014 mm between 0.8 / 0.6, 0.5 / 0.375 and 0.4 / 0.3 mm); quadratic: 0.004 mm at 1.0 / 0.75
SOLVE_STEPS = 4  # load steps from each level of a calibration solve's path to the next: below the buckling
# the end state is the same to 1e-4 mm as with the docking model's 10, at half the cost
DATA_MESH = 0.8  # mm: synthetic data come from this finer mesh by default
CHECK_MESH = 0.75  # the model's discretisation error is estimated against a mesh this much finer
_SAME_POINT = 1e-9  # mm: a point this close along the outline to one of its vertices takes its place
PATCH_VERTICES = 7  # vertices along each wire patch besides its ends, evenly spaced: the mesh at a patch then
# follows it as the geometry moves (with its ends only, a 0.02 mm shell offset moved the markers by 0.029 mm,
# with 7 by 0.005; the response of 0.05 mm: 0.032 and 0.011 mm)
TARGET_MM = 20.0  # length of the scale bar the "target" probe proposes
DATA_CURRENTS = (0.2, 0.3)  # A: below the snap-through of the uniform upper design (about 0.33 A)
SWEEP_CURRENTS = (0.1, 0.2, 0.3, 0.2, 0.1)  # A: the benchmark's protocol, up and down again below the snap
# (about 0.33 A): substrate friction shows as the difference of the two readings at 0.1 and at 0.2 A (its
# hysteresis), which no other effect makes; three distinct levels tell stiffening from a thicker beam
QUICK_DATA = {"mesh_size": 0.7, "order": 1}  # `synthesize` arguments of the quick (linear) setting
MARKER_RADIUS = 0.3  # mm: an ink dot 0.6 mm across; its centroid follows the mean displacement of its material


@dataclass(frozen=True)
class Physics:
    """Everything that defines one FEM solve (hashable, the cache key). Offsets in mm, forces in N."""

    position: str
    design: tuple[float, ...]
    currents: tuple[float, ...]
    """The actuation: current levels, A, applied one after the other from rest (a path, for friction's history)."""
    mesh_size: float
    order: int = MODEL_ORDER
    """Element order, 1 or 2."""
    beam_offset: float = 0.0
    shell_offset: float = 0.0
    gain: float = 1.0
    imbalance: float = 0.0
    wire_shift: float = 0.0
    wire_tilt: float = 0.0
    c20: float = 0.0
    plane_strain: bool = False
    gravity: tuple[float, float] = (0.0, 0.0)
    friction: float = 0.0
    extra_force: tuple = ()
    """((x, y) point, (fx, fy) N): a dead force on the node nearest the point, outside every effect (for tests)."""


def physics_of(values: dict, position: str, design, currents, mesh_size: float, extra_force=(),
               order: int = MODEL_ORDER) -> Physics:
    """The solve that the effect values (full 'effect.param' keys, missing = off) call for, through the
    current levels `currents` (A) in turn."""
    v = {k: p.off for k, p in PARAMS.items()}
    v.update(values)
    return Physics(position=position, design=tuple(float(x) for x in design),
                   currents=tuple(float(c) for c in np.atleast_1d(currents)),
                   mesh_size=float(mesh_size), order=int(order), beam_offset=v["beam_thickness.offset_mm"],
                   shell_offset=v["shell_thickness.offset_mm"], gain=v["sma_gain.gain"],
                   imbalance=v["wire_imbalance.d"], wire_shift=v["wire_shift.dy_mm"],
                   wire_tilt=v["wire_tilt.dy_mm"], c20=v["stiffening.c20_mpa"],
                   plane_strain=v["plane_strain.on"] > 0.5, gravity=(v["gravity.gx_g"], v["gravity.gy_g"]),
                   friction=v["substrate_friction.mu"], extra_force=tuple(extra_force))


def camera_map(values: dict) -> tuple[np.ndarray, np.ndarray]:
    """The camera effects as an affine map of displacements: (scale x rotation (2, 2), frame offset (2,))."""
    s = 1.0 + values.get("camera_scale.s", 0.0)
    a = np.radians(values.get("camera_rotation.angle_deg", 0.0))
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return s * rot, np.array([values.get("camera_offset.dx_mm", 0.0), values.get("camera_offset.dy_mm", 0.0)])


def camera(values: dict, u: np.ndarray) -> np.ndarray:
    """Displacements (..., 2) as the camera effects make them appear."""
    lin, off = camera_map(values)
    return u @ lin.T + off


def bar_readings(values: dict, vector: np.ndarray, levels: int) -> np.ndarray:
    """What the camera makes a still scale bar read: its end-to-end vector at rest minus the true `vector`
    (scale and rotation), then its two ends' motion at each level (the offset alone), flat (2 + 4 levels,)."""
    lin, off = camera_map(values)
    return np.concatenate([lin @ vector - vector, np.tile(off, 2 * levels)])


class SubstrateFriction:
    """Coulomb friction of each node's weight against the table, history and all (the `fem.solve` Potential protocol).

    Each node holds a stick spring of stiffness w / eps with a slip limit w = mu m g (penalty-regularised
    Coulomb, the return mapping of elastoplasticity): its friction force is w z / eps while the spring's
    stretch z is below the slip length eps, and w z / |z| once it slides. Within a load step
    z = e + (x - x_c), from the spring's stretch e and the node's position x_c at the last converged step;
    `commit` moves both on. The energy per node is Huber's function of z, convex and C1: w |z|^2 / (2 eps)
    in stick, w (|z| - eps / 2) in slip. A node that slid one way and is unloaded sticks until the load
    has changed by twice its friction, so a level read on the way down differs from the same level on
    the way up: friction's hysteresis.
    """

    def __init__(self, rest: np.ndarray, weight: np.ndarray, mu: float, eps: float = FRICTION_SLIP):
        self.w, self.eps = mu * np.asarray(weight, float), eps
        self.x_c = np.array(rest, float)
        self.e = np.zeros_like(self.x_c)

    def _z(self, x):
        z = self.e + (np.asarray(x).reshape(self.x_c.shape) - self.x_c)
        r = np.sqrt((z**2).sum(axis=1))
        return z, r, r <= self.eps

    def energy(self, x):
        z, r, stick = self._z(x)
        return float(self.w @ np.where(stick, r**2 / (2 * self.eps), r - self.eps / 2))

    def gradient(self, x):
        z, r, stick = self._z(x)
        return ((self.w / np.where(stick, self.eps, r))[:, None] * z).ravel()

    def hessian(self, x):
        z, r, stick = self._z(x)
        n = len(z)
        zhat = z / np.where(stick, 1.0, r)[:, None]
        slip = (np.eye(2)[None] - zhat[:, :, None] * zhat[:, None, :]) / np.where(stick, 1.0, r)[:, None, None]
        blocks = self.w[:, None, None] * np.where(stick[:, None, None], np.eye(2)[None] / self.eps, slip)
        rows = (2 * np.arange(n)[:, None] + np.arange(2)[None]).repeat(2, axis=1).ravel()
        cols = np.tile(2 * np.arange(n)[:, None] + np.arange(2)[None], (1, 2)).ravel()
        return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(2 * n, 2 * n))

    def max_step(self, x, dx):
        return 1.0

    def update(self, x):
        pass

    def commit(self, x):
        z, r, stick = self._z(x)
        self.e = np.where(stick[:, None], z, self.eps * z / np.maximum(r, np.finfo(float).tiny)[:, None])
        self.x_c = np.array(np.asarray(x).reshape(self.x_c.shape), float)


def _material(ph: Physics):
    mu = 2 * fem.materials.DRAGON_SKIN_10_C10
    if ph.plane_strain:
        bulk = 2 * mu * (1 + PLANE_STRAIN_NU) / (3 * (1 - 2 * PLANE_STRAIN_NU))
        return fem.Yeoh(c20=ph.c20, d1=2.0 / bulk, plane="strain")
    return fem.Yeoh(c20=ph.c20) if ph.c20 else fem.NeoHookean()


@lru_cache(maxsize=1024)
def _solve(ph: Physics):
    """Mesh, displacement fields (levels, n, 2) at the end of each level of the path, whether every level was
    reached, and the mechanism.

    One solve goes through the levels in their order: SOLVE_STEPS load steps from each level to the next
    (`fem.Path`), so history-dependent physics (substrate friction) sees the loading and unloading.
    """
    base = DockingParams()
    spec = base.mechanism.lattice
    heights = base.mechanism.wire_heights
    mp = replace(base.mechanism, lattice=replace(spec, t=spec.t + ph.beam_offset),
                 shell=base.mechanism.shell + ph.shell_offset,
                 wire_heights=(heights[0], heights[1] + ph.wire_shift / spec.H),
                 wire_offsets=((0.0, 0.0), (ph.wire_tilt, 0.0)) if ph.wire_tilt else None)
    mech = build_mechanism(Design.from_vector(ph.design, mp.lattice), ph.position, mp)
    ends = [np.asarray(line.interpolate(f, normalized=True).coords[0]) for a, b in mech.patches for line in (a, b)
            for f in np.linspace(0.0, 1.0, PATCH_VERTICES + 2)]
    mech = replace(mech, region=outline_through(mech.region, ends, clear=_SAME_POINT))
    mesh = mesh_mechanism(mech, ph.mesh_size, ph.order)
    params = replace(base, mechanism=mp, material=_material(ph), mesh_size=ph.mesh_size, element_order=ph.order,
                     wire_gains=(1 + ph.imbalance, 1 - ph.imbalance))
    sma = replace(params.sma, k=params.sma.k * ph.gain)
    path = fem.Path(ph.currents)
    forces = wire_forces(1.0, mech.wire_lengths, sma, params.wire_gains)  # per ampere: the divider is linear
    loads = _loads(mech, mesh, params, forces, ramp=path)
    if any(ph.gravity):
        loads.append(fem.Gravity((G * ph.gravity[0], G * ph.gravity[1])))
    if ph.extra_force:
        point, force = ph.extra_force
        node = int(np.argmin(np.linalg.norm(mesh.points - np.asarray(point), axis=1)))
        # Applied with the first level and held.
        loads.append(fem.NodalForce(np.array([node]), tuple(force), ramp=fem.Path((1.0,) * len(ph.currents))))
    model = fem.ElasticModel(mesh, params.material, thickness=params.thickness)
    # The docking model's barrier (its fixed dhat: one derived from the mesh moves with every geometry change).
    potentials = contact_potentials(mesh, params)
    if ph.friction:
        potentials.append(SubstrateFriction(mesh.points, model.lumped_mass * G, ph.friction))
    result = fem.solve(model, loads, potentials, fem.SolverOptions(steps=SOLVE_STEPS * len(ph.currents)))
    at_levels = result.displacements[SOLVE_STEPS::SOLVE_STEPS]
    return mesh, at_levels, bool(result.converged), mech


def _dot_samples(radius: float) -> np.ndarray:
    """(19, 2) points covering a disc of `radius` evenly (centre, and rings of 6 and 12), mm."""
    rings = [np.zeros((1, 2))]
    for r, k in ((radius / 2, 6), (radius, 12)):
        a = 2 * np.pi * np.arange(k) / k
        rings.append(r * np.column_stack([np.cos(a), np.sin(a)]))
    return np.vstack(rings)


def _dot_mean(mesh, region, u: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """Mean displacement (m, 2) over the material of a disc of `radius` around each point (a marker dot)."""
    points = np.asarray(points, float)
    if radius <= 0:
        return _interpolate(mesh, u, points)
    s = (points[:, None, :] + _dot_samples(radius)[None]).reshape(-1, 2)
    inside = shapely.contains_xy(region, s[:, 0], s[:, 1]).reshape(len(points), -1)
    inside[:, 0] |= ~inside.any(axis=1)  # a dot with no material sample: its centre (which then must be inside)
    flat = inside.ravel()
    d_s = np.zeros((len(s), 2))
    d_s[flat] = _interpolate(mesh, u, s[flat])
    return (d_s.reshape(len(points), -1, 2) * inside[..., None]).sum(axis=1) / inside.sum(axis=1)[:, None]


def displacement_at(ph: Physics, points: np.ndarray, radius: float = MARKER_RADIUS) -> np.ndarray:
    """Displacement (levels, m, 2), mm, of marker dots of `radius` centred at points of the reference mesh at
    each level: the mean over the dot's material, which its centroid follows. Relative to the rest state
    under the same dead loads (the reference image is taken with gravity already acting)."""
    try:
        mesh, u, ok, mech = _solve(ph)
    except ParameterError as exc:  # the effect values give no valid mechanism (e.g. no side shell left)
        raise SolveFailed(ph, str(exc)) from None
    if not ok:
        raise SolveFailed(ph)
    d = np.stack([_dot_mean(mesh, mech.region, ul, points, radius) for ul in u])
    if any(ph.gravity):
        rest = replace(ph, currents=(0.0,), extra_force=())
        mesh0, u0, ok0, mech0 = _solve(rest)
        if not ok0:
            raise SolveFailed(rest)
        d = d - _dot_mean(mesh0, mech0.region, u0[0], points, radius)[None]
    return d


class SolveFailed(RuntimeError):
    """No solution for these effect values: the solve did not converge, or the geometry cannot be built."""

    def __init__(self, ph: Physics, why: str = "the solve did not converge"):
        self.physics = ph
        super().__init__(f"no docking solution for {ph}: {why}")


@dataclass(frozen=True)
class ModelConfig:
    """The user's model: element size and order, and the effects switched on ('effect.param' -> value)."""

    mesh_size: float = MODEL_MESH
    effects: dict = field(default_factory=dict)
    model_error_mm: float | None = None
    """One-sigma discretisation error of the model per coordinate, mm; None estimates it (two extra solves)."""
    element_order: int = MODEL_ORDER
    """2: quadratic triangles (the default); 1: linear, 3-5 times cheaper and stiff in bending (tests)."""

    def __post_init__(self):
        if self.element_order not in (1, 2):
            raise ParameterError("element_order", self.element_order, "1 or 2")
        if not self.mesh_size > 0:
            raise ParameterError("mesh_size", self.mesh_size, "(0, inf) mm")

    @classmethod
    def quick(cls) -> "ModelConfig":
        """Linear triangles at 0.8 mm (for data made with QUICK_DATA): for the test suite and smoke runs,
        not for results (stiff in the lattice's bending)."""
        return cls(mesh_size=0.8, element_order=1)

    @classmethod
    def from_toml(cls, path) -> "ModelConfig":
        """Read `[model] mesh_size, element_order, model_error_mm` and `[effects.NAME] PARAM = VALUE` tables."""
        model, effects = read_config(path, ("mesh_size", "element_order", "model_error_mm"))
        return cls(mesh_size=float(model.get("mesh_size", MODEL_MESH)), effects=effects,
                   model_error_mm=model.get("model_error_mm"),
                   element_order=int(model.get("element_order", MODEL_ORDER)))


def level_labels(currents) -> list[str]:
    """One label per level, each its own: '0.2 A' for a level on the way up, '0.2 A after 0.3 A' for one
    reached by unloading from a higher one, and ', reading 2' (3, ...) on a label that came before.

    The error metrics group readings by (marker, label): two levels of one label would merge two readings
    of a marker into one point."""
    out, seen = [], {}
    for k, c in enumerate(currents):
        top = max(currents[:k], default=0.0)
        label = f"{c:g} A" if c >= top else f"{c:g} A after {top:g} A"
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label}, reading {seen[label]}")
    return out


class DockingMarkerModel:
    """The markers of a measurement predicted by the docking model, for `models.calibration`.

    predict(values) -> (levels x markers x 2,) displacements, mm, for 'effect.param' values on top of the
    configured baseline. `observations` gives the layout, the measured values and their uncertainty.
    """

    def __init__(self, data: Measurement, config: ModelConfig = ModelConfig()):
        from models.calibration import Observations

        self.data, self.config = data, config
        self.effects = REGISTRY
        lv = len(data.currents)
        m = len(data.marker_ids)
        self.systematic = self._discretisation()
        self.model_error = (config.model_error_mm if config.model_error_mm is not None
                            else float(np.sqrt(np.mean(self.systematic**2))))
        measured = np.broadcast_to(data.sigma[None, :, None], (lv, m, 2)) ** 2  # variance of each displacement
        sigma = np.sqrt(measured + self.model_error**2)
        levels = level_labels(data.currents)
        # Each displacement is a reading minus the marker's one reference reading: half its measured variance
        # (two equally sharp readings, measurement.py) is the reference's, shared by all its levels.
        values, sig, shared = [data.displacement.ravel()], [sigma.ravel()], [(measured / 2).ravel()]
        site = [np.repeat(np.tile(np.array(data.marker_ids), lv), 2)]
        cond = [np.repeat(np.repeat(levels, m), 2)]
        bar = data.scale_bar
        if bar is not None:
            # The bar's end-to-end vector as read at rest, against its true one; its ends' motion at each level
            # (the layout of `bar_readings`).
            read = np.concatenate([np.diff(bar.reference, axis=0).ravel() - bar.vector,
                                   (bar.measured - bar.reference).ravel()])
            values.append(read)
            sig.append(np.full(len(read), bar.sigma))
            # the rest vector's own readings (its cross-terms with the ends' motion are left out), then each
            # end's motion at every level, sharing that end's reference reading
            shared.append(np.concatenate([np.zeros(2), np.full(len(read) - 2, bar.sigma**2 / 2)]))
            site.append(np.array(["scale_bar"] * 2 + [f"scale_bar_{e}" for _ in levels for e in (0, 0, 1, 1)]))
            cond.append(np.array(["rest"] * 2 + [c for c in levels for _ in range(4)]))
            self.systematic = np.concatenate([self.systematic, np.zeros(len(read))])
        values = np.concatenate(values)
        self.observations = Observations(
            values=values, sigma=np.concatenate(sig), site=np.concatenate(site), condition=np.concatenate(cond),
            component=np.tile(["x", "y"], len(values) // 2), auxiliary=np.arange(len(values)) >= lv * m * 2,
            shared=np.concatenate(shared))
        self.noise = float(np.sqrt(np.mean(data.sigma**2)))

    def _physics(self, values, currents=None, mesh_size=None):
        v = {**self.config.effects, **values}
        return physics_of(v, self.data.position, self.data.design,
                          self.data.currents if currents is None else currents,
                          mesh_size or self.config.mesh_size, order=self.config.element_order)

    def fields(self, values: dict, points=None, currents=None) -> np.ndarray:
        """(levels, points, 2) displacements as measured (camera included), mm, through the measurement's
        levels in order (or through `currents`, from rest)."""
        v = {**self.config.effects, **values}
        points = self.data.reference if points is None else points
        return camera(v, displacement_at(self._physics(values, currents), points))

    def predict(self, values: dict) -> np.ndarray:
        markers = self.fields(values).ravel()
        bar = self.data.scale_bar
        if bar is None:
            return markers
        return np.concatenate([markers, bar_readings({**self.config.effects, **values}, bar.vector,
                                                     len(self.data.currents))])

    def mesh(self, values: dict | None = None, level: int = -1):
        """The reference mesh, displacement field and mechanism of a level (for figures)."""
        mesh, u, _, mech = _solve(self._physics(values or {}))
        return mesh, u[level], mech

    def probes(self) -> list[dict]:
        """Extra measurements that could separate two effects: markers at other places, another current level."""
        _, _, mech = self.mesh()
        box = np.array(mech.lattice_box.bounds)
        ys = np.linspace(box[1] + 0.5, box[3] - 0.5, 5)
        places = [(x, y) for x in (box[0], box[2]) for y in ys] + [(x, box[3]) for x in np.linspace(box[0], box[2], 5)]
        tip = mech.tab.tip.mean(axis=0)
        places.append((tip[0], tip[1] - 0.5))
        lo, hi = min(self.data.currents), max(self.data.currents)
        return ([{"kind": "marker", "point": p} for p in places]
                + [{"kind": "level", "current": c} for c in (0.5 * lo, min(1.25 * hi, 0.45))]
                + [{"kind": "target"}])

    def predict_probe(self, values: dict, probe: dict) -> np.ndarray:
        if probe["kind"] == "target":
            # A rigid scale bar, TARGET_MM long, lying still beside the tab: it sees the camera only.
            bar = np.array([[0.0, 0.0], [TARGET_MM, 0.0]])
            return (camera({**self.config.effects, **values}, bar) - bar).ravel()
        if probe["kind"] == "marker":
            return self.fields(values, points=np.array([probe["point"]])).ravel()
        return self.fields(values, currents=[probe["current"]]).ravel()

    def describe_probe(self, probe: dict) -> str:
        if probe["kind"] == "target":
            return f"a rigid {TARGET_MM:g} mm scale bar in the images (it measures the camera alone)"
        if probe["kind"] == "marker":
            x, y = probe["point"]
            return f"a marker at ({x:.1f}, {y:.1f}) mm (tab frame) at the measured levels"
        return f"another current level, {probe['current']:.3g} A (from rest), at the same markers"

    def _discretisation(self) -> np.ndarray:
        """Baseline markers on the model's mesh minus on a mesh CHECK_MESH times finer: (n,), mm.

        The model's discretisation error (convergence and remeshing noise), which every prediction carries:
        its RMS is the model's own sigma, added to the markers' in quadrature, and the engine propagates
        the vector itself into the parameters' intervals as a systematic error.
        """
        fine = self.config.mesh_size * CHECK_MESH
        return (displacement_at(self._physics({}), self.data.reference)
                - displacement_at(self._physics({}, mesh_size=fine), self.data.reference)).ravel()


def synthesize(values: dict, *, position: str = "upper", design=(5, 5, 5, 5, 5, 5, 5, 5),
               currents=DATA_CURRENTS, noise_mm: float = 0.02, placement_mm: float = 0.05, seed: int = 0,
               mesh_size: float = DATA_MESH, extra_force=(), scale_bar: bool = True,
               order: int = MODEL_ORDER) -> Measurement:
    """A measurement made by the forward model with hidden effects, on a finer mesh, with noise.

    Markers sit at the lattice-shell interface points of the true geometry, each placed with an error
    (placement_mm, one sigma); positions are then read with noise (noise_mm, one sigma per coordinate).
    With `scale_bar`, a TARGET_MM bar lies still along x below the neck and is read in every image too.
    The file records the noise level, never the effects.
    """
    values = check_values(dict(values))
    # Before the solve: a file that `load` would refuse (noise 0) is not worth minutes of FEM.
    check_range("noise_mm", noise_mm, 0.0, np.inf, lo_open=True, hi_open=True)
    check_range("placement_mm", placement_mm, 0.0, np.inf, hi_open=True)
    for k, c in enumerate(currents):
        check_range(f"currents[{k}]", c, 0.0, np.inf, hi_open=True)
    rng = np.random.default_rng(seed)
    ph = physics_of(values, position, design, currents, mesh_size, extra_force, order)
    mech = _solve(ph)[3]
    true_ref = mech.markers + rng.normal(0.0, placement_mm, mech.markers.shape)
    disp = camera(values, displacement_at(ph, true_ref))
    ref = true_ref + rng.normal(0.0, noise_mm, true_ref.shape)
    measured = true_ref[None] + disp + rng.normal(0.0, noise_mm, disp.shape)
    ids = [f"{side}{k + 1}" for side in "LR" for k in range(len(mech.markers) // 2)]
    bar = None
    if scale_bar:
        lin, off = camera_map(values)
        seen = np.array([[-TARGET_MM / 2, -4.0], [TARGET_MM / 2, -4.0]]) @ lin.T  # read through scale and rotation
        bar = ScaleBar(length=TARGET_MM, angle_deg=0.0, reference=seen + rng.normal(0.0, noise_mm, seen.shape),
                       measured=np.repeat((seen + off)[None], len(currents), axis=0)
                       + rng.normal(0.0, noise_mm, (len(currents), 2, 2)), sigma=noise_mm * np.sqrt(2.0))
    # The reference reading's noise enters every displacement: the per-coordinate sigma of a displacement.
    return Measurement(position=position, design=tuple(float(x) for x in design), currents=tuple(currents),
                       marker_ids=tuple(ids), reference=ref, measured=measured,
                       sigma=np.full(len(ids), noise_mm * np.sqrt(2.0)),
                       nominal={"lattice_beam_mm": 0.95, "top_shell_mm": 1.5, "out_of_plane_mm": 10.0},
                       notes=f"synthetic: {len(currents)} levels, marker noise {noise_mm:g} mm (seed {seed})",
                       scale_bar=bar)
