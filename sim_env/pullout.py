"""Pull-out of a docked tab in MuJoCo, on the geometry of the FEM test `models.pullout`.

The FEM's window (male side with the tab, female side with the slot, the
same clearance) becomes two flexes with the gait scene's resolution,
material, contact and timestep. The female's far edge is anchored; a force
along the pull-out direction, spread over the male's far edge, ramps up
slowly (quasi-static); the pull-out force is the applied force when the
tab's slip passes `metrics.DISCONNECT_FRACTION` of the lock height. The
ground is frictionless here so that only the interlock holds, as in the
2D FEM. The comparison with the FEM is a test
(tests/sim_env/test_mujoco_pullout.py).

Measured (default scene, elliptic cone, frictionless ground; FEM 0.196 N
at mesh 1.6 mm, friction 1.0): the MuJoCo pull-out force depends on the load
rate, because the soft contacts let a loaded tab creep out of its slot.
Ramps to 1 N over 3.5, 4, 4.5, 5, 5.5, 8, 16, 32, 64 and 256 s gave 0.217,
0.205, 0.191, 0.180, 0.171, 0.14, 0.10, 0.074, 0.055 and 0.033 N. The mass
scale moves it most (the milligram-vertex trap): x5, x30, x300 held 0.093,
0.19 and 0.45 N at 0.22 N/s, and 0.022, 0.055 and 0.15 N at 1/64 N/s; a
contact time constant of 0.2 s instead of 0.04 s gave 0.16 N at 0.22 N/s.
`PULL_RAMP` (4.5 s, 0.22 N/s) is where the default scene (x30, 0.04 s)
matches the FEM (0.191 N, -2 %). With MuJoCo's pyramidal cone, the default
until 2026-12-22, the same match needed a 64 s ramp (0.189 N), although on
the ground its friction creeps more (`sim_env.scene`); why the interlock
holds longer under it was not traced. A gait cycle loads the interlock for
about a second at a time, and sustained loads creep further.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from models.pullout import PulloutParams, geometry
from sim_env.metrics import DISCONNECT_FRACTION, slip
from shapely.geometry import LineString

from sim_env.scene import MM, DockPosition, ModuleMesh, SceneParams, _mesh, compile_scene


PULL_RAMP = 4.5
"""Seconds of the force ramp from 0 to 1 N at which MuJoCo's pull-out force matches the FEM's (see above)."""


@dataclass(frozen=True)
class PullResult:
    force: float
    """Applied force at disconnection, N (the ramp's end if it held)."""
    held: bool
    """True if the tab never disconnected over the ramp."""
    forces: np.ndarray
    slips: np.ndarray
    """Slip (m) after each step of the ramp."""


def pull_scene(scene: SceneParams, test: PulloutParams = PulloutParams()):
    """The pull-out window as a two-flex MuJoCo scene, with the clamp and anchor vertex ids."""
    g = geometry(replace(test, gap=scene.gap))
    dock = LineString([(-test.half_width, 0.0), (test.half_width, 0.0)])
    meshes, clamps = [], []
    for part, far_y in (("male", g["male_far_y"]), ("female", g["female_far_y"])):
        pts, tris = _mesh(g[part], dock, scene)
        meshes.append(ModuleMesh(topology_index=0, points=pts * MM, triangles=tris.astype(int),
                                 corners=np.array([[0.0, 0.0]]), docked_slot=None,
                                 tab_mask=np.zeros(len(tris), bool)))
        clamps.append(np.flatnonzero(np.abs(pts[:, 1] - far_y) < 0.5))
    # In the FEM's tab frame the tab is the male side's part beyond the chord (y > 0).
    male = meshes[0].points
    tab = np.flatnonzero(male[:, 1] > 0.0)
    slot = np.arange(len(meshes[1].points))
    pos = DockPosition(name=f"pull_{test.k}", k=test.k, row=g["feature"].row, male=0, tab=tab, slot=slot,
                       axis=g["axis"], lock_height=g["lock_height"] * MM)
    sc = compile_scene(tuple(meshes), (pos,), replace(scene, ground_friction=1e-6),
                       anchored=(np.array([], int), clamps[1]))
    return sc, clamps[0], pos


def pull(scene: SceneParams = SceneParams(), test: PulloutParams = PulloutParams(), max_force: float = 1.0,
         ramp_seconds: float = PULL_RAMP) -> PullResult:
    """Ramp the pull from 0 to `max_force` (N) over `ramp_seconds` and find where the tab lets go."""
    sc, clamp, pos = pull_scene(scene, test)
    m, d = sc.model, mujoco.MjData(sc.model)
    dt = m.opt.timestep
    weights = sc.vertex_mass[0][clamp] / sc.vertex_mass[0][clamp].sum()
    adr = sc.dofadr[0][clamp]
    n = int(round(ramp_seconds / dt))
    forces, slips = [], []
    for i in range(n):
        f = max_force * (i + 1) / n
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[adr[:, 0]] = f * pos.axis[0] * weights
        d.qfrc_applied[adr[:, 1]] = f * pos.axis[1] * weights
        mujoco.mj_step(m, d)
        s, _ = slip(sc, d, pos)
        forces.append(f)
        slips.append(s)
        if s > DISCONNECT_FRACTION * pos.lock_height:
            return PullResult(force=f, held=False, forces=np.array(forces), slips=np.array(slips))
    return PullResult(force=max_force, held=True, forces=np.array(forces), slips=np.array(slips))
