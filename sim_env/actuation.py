"""SMA limb actuation: a current per limb, the wire force of `models.sma`, its thermal lag, applied along the wire.

Each limb (one per face edge) carries one SMA wire on a straight path parallel
to the limb's edge, inset from the edge chord toward the module centre
(`WireParams`). Its tension F = k I L (`models.sma.wire_forces`, L the free
length in mm) pulls the two anchor patches at its ends toward each other
along the wire's present direction, so the limb's edge side shortens and the
limb bends in the module plane. The wire's activation follows the first-order
thermal lag `models.sma.thermal_step` (heating and cooling time constants), so
a limb switched off keeps pulling while it cools: the gait period matters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from fem.elements import locate
from fem.mesh import Mesh
from models.errors import check_range
from models.sma import SMAParams, thermal_step, wire_forces
from sim_env.scene import MM, Scene


@dataclass(frozen=True)
class WireParams:
    """Where the limb's wire runs and how much current drives it."""

    sma: SMAParams = field(default_factory=SMAParams)
    current: float = 0.5
    """Current of an 'on' limb, A, in [0, sma.max_current]."""
    inset: float = 0.3
    """Distance of the wire from the edge chord, as a fraction of the chord-to-centre distance."""
    span: float = 0.6
    """Length of the wire as a fraction of the chord at its inset."""

    def __post_init__(self):
        check_range("current", self.current, 0.0, self.sma.max_current)
        check_range("inset", self.inset, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range("span", self.span, 0.0, 1.0, lo_open=True)


@dataclass(frozen=True)
class Wire:
    """One limb's wire: its module, limb slot, the vertices around each end and the free length.

    Each end is a point of the flex: the three vertices of the rest triangle that holds it and its
    barycentric coordinates there, so that the end moves with the material and the force acts at it (its
    resultant and moment are the force's at the end), whatever the mesh."""

    module: int
    slot: int
    ends: tuple[np.ndarray, np.ndarray]
    weights: tuple[np.ndarray, np.ndarray]
    """Barycentric coordinates of each end in its triangle (the force is shared in these proportions)."""
    length_mm: float


def limb_wires(scene: Scene, params: WireParams = WireParams()) -> tuple[Wire, ...]:
    """The wires of every limb of every module in the scene."""
    wires = []
    for i, m in enumerate(scene.modules):
        flex = Mesh(m.points / MM, m.triangles)
        centre = m.corners.mean(axis=0) / MM
        n = len(m.corners)
        for k in range(n):
            c0, c1 = m.corners[k] / MM, m.corners[(k + 1) % n] / MM
            # Points of the chord moved toward the centre by the inset: a shorter parallel line.
            q0, q1 = (c + params.inset * (centre - c) for c in (c0, c1))
            qm = (q0 + q1) / 2
            e0, e1 = qm + params.span * (q0 - qm), qm + params.span * (q1 - qm)
            # The docked limb's inner end falls in a slot of the jigsaw edge, 8.8 mm from the flex: it is
            # taken at the nearest point of the flex.
            tri, lam = locate(flex, np.array([e0, e1]), tolerance=np.inf)
            wires.append(Wire(module=i, slot=k, ends=tuple(flex.triangles[tri]), weights=tuple(lam),
                              length_mm=float(np.linalg.norm(e1 - e0))))
    return tuple(wires)


class Actuator:
    """The wires of a scene, their thermal state and the forces they apply."""

    def __init__(self, scene: Scene, params: WireParams = WireParams(), gains: np.ndarray | None = None):
        self.scene, self.params = scene, params
        self.wires = limb_wires(scene, params)
        self.gains = np.ones(len(self.wires)) if gains is None else np.asarray(gains, dtype=float)
        self.activation = np.zeros(len(self.wires))
        full = params.sma.max_current
        self.full_force = np.array([wire_forces(full, [w.length_mm], params.sma)[0] for w in self.wires])

    def index(self, module: int, slot: int) -> int:
        return next(i for i, w in enumerate(self.wires) if w.module == module and w.slot == slot)

    def step(self, data: mujoco.MjData, currents: np.ndarray, dt: float) -> None:
        """Advance the thermal lag by dt under `currents` (A per wire) and write the wire forces."""
        command = currents / self.params.sma.max_current
        self.activation = thermal_step(self.activation, command, dt, self.params.sma)
        self.apply(data)

    def tension(self) -> np.ndarray:
        """Present tension of every wire, N: the full-current force times the activation and gain."""
        return self.full_force * self.activation * self.gains

    def apply(self, data: mujoco.MjData) -> None:
        data.qfrc_applied[:] = 0.0
        tension = self.tension()
        for w, f in zip(self.wires, tension):
            if f <= 0:
                continue
            adr = self.scene.dofadr[w.module]
            q = self.scene.qadr[w.module]
            pts = self.scene.modules[w.module].points
            a = (pts[w.ends[0]] + data.qpos[q[w.ends[0], :2]]).T @ w.weights[0]
            b = (pts[w.ends[1]] + data.qpos[q[w.ends[1], :2]]).T @ w.weights[1]
            u = (b - a) / np.linalg.norm(b - a)
            for ids, wt, sign in ((w.ends[0], w.weights[0], 1.0), (w.ends[1], w.weights[1], -1.0)):
                data.qfrc_applied[adr[ids, 0]] += sign * f * u[0] * wt
                data.qfrc_applied[adr[ids, 1]] += sign * f * u[1] * wt
