"""The Gymnasium environment of docked soft modules: SMA limb currents in; poses, limbs, wires, docks out.

The env is a thin layer over `sim_env.gait.Runner`: `step` holds the action's
currents for one control period with `Runner.drive`, the same call the gait's
`Runner.advance` makes, so an open-loop gait through the env reproduces
`sim_env.gait.run` (tests/sim_env/test_env.py). Registered ids: `sim_env.envs`.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from models.errors import ParameterError, check_range
from sim_env.gait import GaitParams, Runner, design_params, params_from
from sim_env.metrics import assembly_pose, disconnected, velocities
from sim_env.scene import MM, build_pair

TASKS = ("move", "rotate", "hold")
MODULE_COUNTS = (2,)
"""Assemblies the scene builder makes: `scene.build_pair`."""
HOLD_DISTURBANCE = 0.1
"""Default push on each module in the 'hold' task, N (standard deviation per axis, redrawn every step)."""
_PERIOD_TOLERANCE = 1e-9  # relative: the control period must be a whole number of force updates


def _wrap(angle: float) -> float:
    return float(np.angle(np.exp(1j * angle)))


class PuzzleDockEnv(gym.Env):
    """Docked soft modules on the ground, driven by the SMA current of every limb (MuJoCo 2D flexes).

    ## Description
    Two modules of the cube topology, docked along one jigsaw edge (`sim_env.scene.build_pair`: four
    docking positions `outer_1`, `inner_2`, `inner_3`, `outer_4`), lie on the ground. Each limb carries one
    SMA wire whose tension k I L lags the current through the first-order thermal model of `models.sma`
    (`sim_env.actuation`). A step holds the action's currents for `control_period` seconds, exactly as
    `sim_env.gait.Runner.drive` (the gait's stepping: the wire forces and the thermal lag are updated
    every `force_every` physics steps, so `control_period` must be a multiple of force_every x timestep).

    ## Action space
    `Box(0, max_current, (n_wires,), float32)`: the current of every limb's wire, A, module-major (index
    4 i + k is limb slot k of module i for the pair: 8 wires); `max_current` is the SMA model's safe
    maximum (`models.sma.SMAParams.max_current`, 1 A by default). Values outside the box are clipped to
    it before they reach the physics (`info["action_clipped"]`); NaN or infinite values and a wrong
    shape raise `ParameterError` naming the action and the valid range. The docked limbs' wires carry
    no current (`docked_limbs="idle"`, the default), as on the hardware, whose bridge holds them at 0
    whatever it is sent (`sim_env.hardware.ChannelMap.idle`), and as in the gait; their action entries
    are then ignored (`info["current"]` shows 0 there). `docked_limbs="driven"` lets them carry what
    they are given, for studies of actuating across the interlock (1 A on them moves the limb tips up to
    1.45 mm in a second). `sim_env.wrappers.LimbStates` maps on/off limb states to currents with the
    gait's rules.

    ## Observation space
    `Dict` of float32 arrays:

    | key | shape | content, units |
    | --- | --- | --- |
    | `pose` | (modules, 3) | x, y (m), heading (rad, [-pi, pi]) of each module from rest (rigid fit) |
    | `velocity` | (modules, 3) | vx, vy (m/s), angular rate (rad/s) of each module (mass-weighted fit) |
    | `tips` | (n_wires, 2) | world x, y (m) of each limb's tip: the vertex nearest its edge chord's middle |
    | `activation` | (n_wires,) | thermal-lag state of each wire, 0 cold .. 1 hot (tension = activation x full force) |
    | `engagement` | (positions,) | 1 - slip / lock height at each docking position, clipped to [0, 1] |

    ## Rewards
    `reward = reward_task + reward_slip + reward_energy`, each term in `info`:

    - `reward_task`, by `task`: `"move"`: task_weight x the assembly's displacement along `direction` during
      the step, mm; `"rotate"`: task_weight x its heading change in the sense `spin`, degrees; `"hold"`:
      -task_weight x its drift from the pose at reset (mm of the centroid + degrees of heading), while every
      module is pushed by a random force (`disturbance`, N per axis, redrawn each step from `np_random`).
      The assembly's pose is one rigid fit of all vertices.
    - `reward_slip`: -slip_weight x the sum over docking positions of max(slip, 0) / lock height, after the step.
    - `reward_energy`: -energy_weight x the electrical energy of the step, J: sum of I^2 R x control_period,
      R = resistance_per_length x free length + lead_resistance (`models.sma`).

    ## Starting state
    The rest pose displaced rigidly as a whole (x, y ~ N(0, pose_noise) m, heading ~ N(0, heading_noise) rad,
    from `self.np_random`), the wires cold, then `params.settle` seconds at zero current. The wires' force
    gains (their 5% spread) belong to the robot: `params.seed` fixes them at construction.

    ## Episode end
    Terminated when a docking position disconnects (slip > 90% of the lock height, or the tab lifted over
    the slot: `sim_env.metrics.disconnected`) if `terminate_on_disconnect`. Truncated by `TimeLimit`: the
    registered ids set `max_episode_steps` (`sim_env.envs`); the env itself never truncates.

    ## Arguments
    - `n_modules` (2): modules in the assembly; only 2 (a docked pair) is built.
    - `design` (None): a `models.lattice.Design` or 'h1,h2,h3:w1,...,w5' (mm); its lattice FEM sets the male
      tabs' stiffness (`sim_env.gait.design_params`). With `params` None, None means the uniform design.
    - `params` (None): `sim_env.gait.GaitParams` (scene, wires, settle, force_every, seed of the gains);
      None: the gait's defaults with the design's tab stiffness, as `puzzlebot gait`. Its gait, period,
      cycles and scenario are not used by the env (`LimbStates` uses the scenario).
    - `task` ("move"), `direction` (0 rad, world frame, for "move"), `spin` (+1 counter-clockwise or -1, for "rotate").
    - `control_period` (0.2 s): seconds per step (10 physics steps of 20 ms).
    - `pose_noise` (0.005 m), `heading_noise` (0.05 rad): the initial rigid displacement's standard deviations.
    - `disturbance` (None: `HOLD_DISTURBANCE` = 0.1 N for "hold", 0 otherwise), N.
    - `task_weight` (1), `slip_weight` (1), `energy_weight` (0.01 per J).
    - `terminate_on_disconnect` (True).
    - `docked_limbs` ("idle": the docked limbs' wires carry no current, as on the hardware; or "driven").
    - `render_mode` (None, "rgb_array": offscreen `mujoco.Renderer` frames (height, width, 3) uint8;
      "human": the passive MuJoCo viewer), `width` (320), `height` (240). A mode this machine cannot run
      raises RuntimeError with the reason at construction.

    ## Info
    The reward terms; `slip`, `lift` (m per position), `disconnected` (bool per position), `assembly_pose`
    (x, y m, heading rad), `time` (simulated s since reset, the settle included); after a step also
    `current` (A per wire, as applied), `energy` (J) and `action_clipped`.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(self, n_modules: int = 2, design=None, params: GaitParams | None = None, task: str = "move",
                 direction: float = 0.0, spin: int = 1, control_period: float = 0.2, pose_noise: float = 0.005,
                 heading_noise: float = 0.05, disturbance: float | None = None, task_weight: float = 1.0,
                 slip_weight: float = 1.0, energy_weight: float = 0.01, terminate_on_disconnect: bool = True,
                 render_mode: str | None = None, width: int = 320, height: int = 240, docked_limbs: str = "idle"):
        if n_modules not in MODULE_COUNTS:
            raise ParameterError("n_modules", n_modules, " or ".join(map(str, MODULE_COUNTS)),
                                 why="the scene builder makes a docked pair only")
        if task not in TASKS:
            raise ParameterError("task", task, ", ".join(TASKS))
        if spin not in (1, -1):
            raise ParameterError("spin", spin, "1 (counter-clockwise) or -1 (clockwise)")
        if docked_limbs not in ("idle", "driven"):
            raise ParameterError("docked_limbs", docked_limbs, "'idle' or 'driven'")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ParameterError("render_mode", render_mode, "None, " + ", ".join(self.metadata["render_modes"]))
        disturbance = (HOLD_DISTURBANCE if task == "hold" else 0.0) if disturbance is None else disturbance
        for name, value in (("pose_noise", pose_noise), ("heading_noise", heading_noise),
                            ("disturbance", disturbance), ("task_weight", task_weight),
                            ("slip_weight", slip_weight), ("energy_weight", energy_weight)):
            check_range(name, value, 0.0, np.inf, hi_open=True)
        check_range("direction", direction, -np.inf, np.inf, lo_open=True, hi_open=True)
        self.params = _params(design, params)
        dt, every = self.params.scene.timestep, self.params.force_every
        check_range("control_period", control_period, 0.0, np.inf, lo_open=True, hi_open=True)
        updates = control_period / (every * dt)
        if abs(updates - round(updates)) > _PERIOD_TOLERANCE * updates:
            raise ParameterError("control_period", control_period,
                                 f"a positive multiple of force_every x timestep = {every * dt:g} s")
        self.n_modules, self.task, self.direction, self.spin = n_modules, task, float(direction), spin
        self.control_period, self.substeps = float(control_period), int(round(updates)) * every
        self.pose_noise, self.heading_noise, self.disturbance = pose_noise, heading_noise, disturbance
        self.weights = {"task": task_weight, "slip": slip_weight, "energy": energy_weight}
        self.terminate_on_disconnect = terminate_on_disconnect

        self.scene = build_pair(self.params.scene)
        self.runner = Runner(self.params, self.scene)
        sc, act = self.scene, self.runner.actuator
        sma = self.params.wires.sma
        n_wires, n_pos = len(act.wires), len(sc.positions)
        self._resistance = np.array([sma.resistance_per_length * w.length_mm + sma.lead_resistance
                                     for w in act.wires])
        self._lock = np.array([p.lock_height for p in sc.positions])
        self._tips = [(w.module, _tip_vertex(sc.modules[w.module], w.slot)) for w in act.wires]
        self._bodies = [sc.model.dof_bodyid[d[:, 0]] for d in sc.dofadr]
        self._push_share = [m / m.sum() for m in sc.vertex_mass]
        self._driven = np.array([docked_limbs == "driven" or sc.modules[w.module].docked_slot != w.slot
                                 for w in act.wires])

        self.action_space = spaces.Box(0.0, sma.max_current, (n_wires,), np.float32)
        inf = np.inf
        pose_hi = np.tile(np.array([inf, inf, np.pi], np.float32), (n_modules, 1))
        self.observation_space = spaces.Dict({
            "pose": spaces.Box(-pose_hi, pose_hi, dtype=np.float32),
            "velocity": spaces.Box(-inf, inf, (n_modules, 3), np.float32),
            "tips": spaces.Box(-inf, inf, (n_wires, 2), np.float32),
            "activation": spaces.Box(0.0, 1.0, (n_wires,), np.float32),
            "engagement": spaces.Box(0.0, 1.0, (n_pos,), np.float32),
        })

        self.metadata = {**self.metadata, "render_fps": 1.0 / self.control_period}
        for name, value in (("width", width), ("height", height)):
            if not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ParameterError(name, value, "integers in [1, inf) pixels")
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)
        self._renderer = self._viewer = self._render_data = None
        if render_mode is not None:
            self._open_renderer()
        self._reference = self._last = np.zeros(3)

    # -- the Gymnasium API -------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise ParameterError("options", sorted(options), "none (PuzzleDockEnv.reset takes no options)")
        r, sc = self.runner, self.scene
        r.reset()
        shift = self.np_random.normal(0.0, self.pose_noise, 2)
        turn = self.np_random.normal(0.0, self.heading_noise)
        rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
        for i, m in enumerate(sc.modules):  # the slides' qpos are offsets from the rest positions
            r.data.qpos[sc.qadr[i][:, :2]] = m.points @ rot.T + shift - m.points
        r.drive(self.params.settle, np.zeros(len(r.actuator.wires)))
        slip, lift, poses = r.measure()
        self._reference = self._last = assembly_pose(sc, r.data)
        if self.render_mode == "human":
            self.render()
        return self._observe(slip, poses), self._info(slip, lift, self._last)

    def step(self, action):
        currents, clipped = self._currents(action)
        r, sc = self.runner, self.scene
        if self.disturbance > 0:
            push = self.np_random.normal(0.0, self.disturbance, (self.n_modules, 2))
            for i, bodies in enumerate(self._bodies):
                r.data.xfrc_applied[bodies, :2] = push[i] * self._push_share[i][:, None]
        r.drive(self.control_period, currents)
        slip, lift, poses = r.measure()
        pose = assembly_pose(sc, r.data)
        energy = float(currents ** 2 @ self._resistance * self.control_period)
        w = self.weights
        terms = {"reward_task": w["task"] * self._task_term(pose),
                 "reward_slip": -w["slip"] * float(np.sum(np.maximum(slip, 0.0) / self._lock)),
                 "reward_energy": -w["energy"] * energy}
        self._last = pose
        info = {**terms, **self._info(slip, lift, pose), "current": currents, "energy": energy,
                "action_clipped": clipped}
        reward = terms["reward_task"] + terms["reward_slip"] + terms["reward_energy"]
        terminated = bool(self.terminate_on_disconnect and info["disconnected"].any())
        if self.render_mode == "human":
            self.render()
        return self._observe(slip, poses), reward, terminated, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: pass render_mode='rgb_array' or 'human' to the env")
            return None
        rd = self._render_data
        # A scratch copy for the derived quantities: rendering never touches the simulated data.
        rd.qpos[:], rd.qvel[:] = self.runner.data.qpos, self.runner.data.qvel
        mujoco.mj_forward(self.scene.model, rd)
        if self.render_mode == "human":
            if self._viewer is None:
                from mujoco import viewer

                self._viewer = viewer.launch_passive(self.scene.model, rd)
            self._viewer.sync()
            return None
        from sim_env.video import camera

        self._renderer.update_scene(rd, camera((*self._last[:2], 0.0)))
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
        if self._viewer is not None:
            self._viewer.close()
        self._renderer = self._viewer = None

    # -- helpers -----------------------------------------------------------------------------------

    def _open_renderer(self) -> None:
        from sim_env.video import gl_support, viewer_support

        reason = gl_support() if self.render_mode == "rgb_array" else viewer_support()
        if reason:
            raise RuntimeError(f"render_mode={self.render_mode!r} cannot run here: {reason}")
        self._render_data = mujoco.MjData(self.scene.model)
        if self.render_mode == "rgb_array":
            self._renderer = mujoco.Renderer(self.scene.model, self.height, self.width)

    def _currents(self, action) -> tuple[np.ndarray, bool]:
        """The action as float64 currents within the box (the docked limbs' 0 unless driven), and whether any
        was outside the box."""
        a = np.asarray(action, dtype=float)
        top, shape = self.params.wires.sma.max_current, self.action_space.shape
        valid = f"finite currents in [0, {top:g}] A, shape {shape}"
        if a.shape != shape:
            raise ParameterError("action shape", a.shape, valid)
        if not np.isfinite(a).all():
            raise ParameterError("action", a.tolist(), valid)
        # Clipped to the SMA's maximum itself; flagged only outside the float32 box the policy sees (its
        # high, float32(max_current), may lie above max_current: 0.30000001 for 0.3).
        outside = (a < self.action_space.low) | (a > self.action_space.high)
        return np.where(self._driven, np.clip(a, 0.0, top), 0.0), bool(outside.any())

    def _task_term(self, pose: np.ndarray) -> float:
        if self.task == "move":
            u = np.array([np.cos(self.direction), np.sin(self.direction)])
            return float((pose[:2] - self._last[:2]) @ u / MM)
        if self.task == "rotate":
            return self.spin * float(np.degrees(_wrap(pose[2] - self._last[2])))
        drift = pose - self._reference
        return -(float(np.linalg.norm(drift[:2])) / MM + abs(float(np.degrees(_wrap(drift[2])))))

    def _observe(self, slip: np.ndarray, poses: np.ndarray) -> dict:
        sc, d = self.scene, self.runner.data
        verts = [sc.vertices(d, i)[:, :2] for i in range(self.n_modules)]
        return {
            "pose": poses.astype(np.float32),
            "velocity": velocities(sc, d).astype(np.float32),
            "tips": np.array([verts[i][v] for i, v in self._tips], np.float32),
            "activation": self.runner.actuator.activation.astype(np.float32),
            "engagement": np.clip(1.0 - slip / self._lock, 0.0, 1.0).astype(np.float32),
        }

    def _info(self, slip: np.ndarray, lift: np.ndarray, pose: np.ndarray) -> dict:
        radius = self.params.scene.radius * MM
        return {"slip": slip, "lift": lift, "assembly_pose": pose.copy(), "time": self.runner.time,
                "disconnected": np.array([disconnected(s, h, p, radius)
                                          for s, h, p in zip(slip, lift, self.scene.positions)])}


def _params(design, params: GaitParams | None) -> GaitParams:
    if isinstance(design, str):
        from models.lattice import Design, check_design

        design = Design.parse(design)
        check_design(design)
    if params is None:
        return params_from({}) if design is None else design_params(design)[0]
    return params if design is None else design_params(design, params)[0]


def _tip_vertex(module, slot: int) -> int:
    """The vertex nearest the middle of limb `slot`'s edge chord."""
    n = len(module.corners)
    mid = (module.corners[slot] + module.corners[(slot + 1) % n]) / 2
    return int(np.argmin(np.linalg.norm(module.points - mid, axis=1)))
