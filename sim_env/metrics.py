"""Docking metrics: slip of each male tab out of its slot, engagement, disconnection, module poses and velocities.

Slip is measured in the female module's local frame around the slot (a 2D
rigid fit of the slot's surrounding vertices from rest to now), so rigid
motion of the pair, and of the pair's members together, is not slip: the
male tab's centroid, mapped back into that frame, moves along the pull-out
direction (from the tab's free end toward its neck) by the slip. The lock
height is the tab's depth from its neck line to its free end; engagement is
1 - slip / lock height, clipped to [0, 1].
"""

from __future__ import annotations

import mujoco
import numpy as np

from models.topology import rigid_fit
from sim_env.scene import DockPosition, Scene

DISCONNECT_FRACTION = 0.9
"""A position counts as disconnected once its slip exceeds this fraction of the lock height
(the tab's widest part has then left the slot's neck), or its tab has ridden over the slot."""


def slip(scene: Scene, data: mujoco.MjData, pos: DockPosition) -> tuple[float, float]:
    """(slip along the pull-out direction, m; height of the tab above the slot, m) at one position."""
    female = 1 - pos.male
    f_ref = scene.modules[female].points[pos.slot]
    f_now = scene.vertices(data, female)[pos.slot]
    r, t = rigid_fit(f_ref, f_now[:, :2])
    tab_now = scene.vertices(data, pos.male)[pos.tab]
    tab_in_ref = (tab_now[:, :2].mean(axis=0) - t) @ r
    rest = scene.modules[pos.male].points[pos.tab].mean(axis=0)
    lift = tab_now[:, 2].mean() - f_now[:, 2].mean()
    return float((tab_in_ref - rest) @ pos.axis), float(lift)


def _pose(rest: np.ndarray, now: np.ndarray) -> list[float]:
    r, t = rigid_fit(rest, now)
    c = rest.mean(axis=0)
    return [*(c @ r.T + t - c), np.arctan2(r[1, 0], r[0, 0])]


def poses(scene: Scene, data: mujoco.MjData) -> np.ndarray:
    """(modules, 3): x, y (m) and heading (rad) of each module relative to its rest pose."""
    return np.asarray([_pose(m.points, scene.vertices(data, i)[:, :2]) for i, m in enumerate(scene.modules)])


def assembly_pose(scene: Scene, data: mujoco.MjData) -> np.ndarray:
    """(3,): x, y (m) and heading (rad) of all modules together relative to rest (one fit of every vertex)."""
    rest = np.vstack([m.points for m in scene.modules])
    now = np.vstack([scene.vertices(data, i)[:, :2] for i in range(len(scene.modules))])
    return np.asarray(_pose(rest, now))


def velocities(scene: Scene, data: mujoco.MjData) -> np.ndarray:
    """(modules, 3): vx, vy (m/s) and angular rate (rad/s) of each module: the mass-weighted rigid fit
    of its vertices' velocities (linear momentum over mass, angular momentum over the polar moment)."""
    out = []
    for i, mass in enumerate(scene.vertex_mass):
        w = mass / mass.sum()
        x, v = scene.vertices(data, i)[:, :2], data.qvel[scene.dofadr[i][:, :2]]
        r, dv = x - w @ x, v - w @ v
        omega = w @ (r[:, 0] * dv[:, 1] - r[:, 1] * dv[:, 0]) / (w @ (r * r).sum(axis=1))
        out.append([*(w @ v), omega])
    return np.asarray(out)


def disconnected(slip_m: float, lift_m: float, pos: DockPosition, radius_m: float) -> bool:
    """Out of the slot along the pull-out direction, or lifted over it by more than the contact thickness."""
    return slip_m > DISCONNECT_FRACTION * pos.lock_height or lift_m > 2 * radius_m


def penetrations(scene: Scene, data: mujoco.MjData) -> int:
    """Vertices of any module lying inside another module's deformed triangles, or below the ground."""
    from matplotlib.tri import Triangulation

    count = 0
    verts = [scene.vertices(data, i) for i in range(len(scene.modules))]
    for i, vi in enumerate(verts):
        count += int(np.sum(vi[:, 2] < -scene.z0))
        for j, vj in enumerate(verts):
            if i != j:
                tri = Triangulation(vj[:, 0], vj[:, 1], scene.modules[j].triangles)
                count += int(np.sum(tri.get_trifinder()(vi[:, 0], vi[:, 1]) >= 0))
    return count
