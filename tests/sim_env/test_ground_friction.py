"""The ground's friction in the scene against Coulomb's law: a flex square of the scene's material, mass
scaling and contacts, pushed along the ground by a uniform force at an angle to the world's axes.

Coulomb's friction is isotropic: below mu W the square holds (here: creeps, MuJoCo's soft friction, slowly)
whatever the direction of the push, and above it slides as a rigid body with the acceleration
(F - mu W) / M, M the square's mass as the model has it (`mass_scale` times its own).
"""

from dataclasses import replace

import mujoco
import numpy as np
import pytest
import triangle

from sim_env.gait import GaitParams, run
from sim_env.scene import MM, ModuleMesh, SceneParams, build_pair, compile_scene

SIDE = 60.0  # mm
PUSH_SECONDS = 4.0


def _pushed(params: SceneParams, fraction: float, degrees: float) -> float:
    """How far (mm) the square's centroid moves in PUSH_SECONDS under `fraction` of mu W at `degrees` to x."""
    xs = np.linspace(0.0, SIDE, 7)
    points = np.array([(x, y) for y in xs for x in xs])
    triangles = triangle.triangulate({"vertices": points}, "")["triangles"].astype(int)
    square = ModuleMesh(topology_index=0, points=points * MM, triangles=triangles, corners=np.zeros((1, 2)),
                        docked_slot=None, tab_mask=np.zeros(len(triangles), bool))
    scene = compile_scene((square,), (), params)
    model, data = scene.model, mujoco.MjData(scene.model)
    share = scene.vertex_mass[0] / scene.vertex_mass[0].sum()
    weight = scene.vertex_mass[0].sum() * 9.81  # the physical weight: the model's mass x its gravity
    for _ in range(int(1.0 / model.opt.timestep)):  # settle onto the ground
        mujoco.mj_step(model, data)
    force = fraction * params.ground_friction * weight * np.array([np.cos(np.radians(degrees)),
                                                                    np.sin(np.radians(degrees))])
    start = scene.vertices(data, 0)[:, :2].T @ share
    for _ in range(int(round(PUSH_SECONDS / model.opt.timestep))):
        data.qfrc_applied[scene.dofadr[0][:, 0]] = force[0] * share
        data.qfrc_applied[scene.dofadr[0][:, 1]] = force[1] * share
        mujoco.mj_step(model, data)
    return float(np.linalg.norm(scene.vertices(data, 0)[:, :2].T @ share - start)) / MM


@pytest.mark.parametrize("degrees", [0.0, 22.5, 45.0, 67.5])
def test_the_ground_holds_below_mu_w_and_lets_go_above_it_in_every_direction(degrees):
    params = SceneParams()
    # 0.9 mu W: held, but for the soft friction's creep (0.44 mm/s measured, at any angle)
    assert _pushed(params, 0.9, degrees) < 3.0
    # 1.1 mu W: a rigid slide, x = (F - mu W) / M t^2 / 2 with M = mass_scale x the physical mass
    excess = 0.1 * params.ground_friction * 9.81 / params.mass_scale  # m/s^2
    assert _pushed(params, 1.1, degrees) == pytest.approx(0.5 * excess * PUSH_SECONDS ** 2 / MM, rel=0.03)


def test_the_pyramidal_cone_holds_less_than_mu_w_off_the_world_axes():
    """Why the scene's default cone is elliptic: MuJoCo's pyramidal cone holds |f_x| + |f_y| <= mu N, mu W
    along an axis but mu W / (cos + sin) = 0.71 mu W at 45 degrees, so 0.9 mu W holds along x and slides
    there."""
    params = SceneParams(cone="pyramidal")
    assert _pushed(params, 0.9, 0.0) < 10.0
    assert _pushed(params, 0.9, 45.0) > 100.0


def test_the_docked_pairs_slip_does_not_depend_on_its_heading_in_the_world():
    """Two gait cycles of the default pair, and of the same pair turned by 45 degrees about the vertical:
    an isotropic ground gives the same slips to round-off (measured: equal to 5 digits). With the pyramidal
    cone the turned pair slipped 4-14 % more after two cycles (0.974 / 0.413 / 0.325 / 0.504 against 0.934
    / 0.373 / 0.284 / 0.463 mm)."""
    params = GaitParams(cycles=2)
    pair = build_pair(params.scene)
    c, s = np.cos(np.radians(45.0)), np.sin(np.radians(45.0))
    turn = np.array([[c, -s], [s, c]])
    modules = tuple(replace(m, points=m.points @ turn.T, corners=m.corners @ turn.T) for m in pair.modules)
    turned = compile_scene(modules, tuple(replace(q, axis=q.axis @ turn.T) for q in pair.positions), pair.params)
    slip, slip_turned = run(params, pair).slip, run(params, turned).slip
    assert slip[-1].min() > 1e-4  # every position has slipped (0.31-0.93 mm)
    np.testing.assert_allclose(slip_turned, slip, rtol=1e-4, atol=1e-9)
