"""Gaits of docked modules: limb on/off states cycled with a period; runs, slip series, scenarios.

A state is a bitmask over a module's limbs (bit k: the wire of limb slot k
is heated); the 4-limb module has 16 states and a gait is a cycle of them,
each held for period / len(gait). The rotation gait heats one limb after the
other around the module. Docked limbs stay idle whatever the state says.
Scenarios: 'collective' (both modules run the gait, in phase) and 'single'
(module 0 runs it, module 1 is passive).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache

import mujoco
import numpy as np

from models.errors import ParameterError, check_range
from sim_env.actuation import Actuator, WireParams
from sim_env.metrics import disconnected, poses, slip
from sim_env.scene import Scene, SceneParams, build_pair

ROTATION = (0b0001, 0b0010, 0b0100, 0b1000)
"""The rotation gait of a 4-limb module: each limb in turn, around the module."""
SCENARIOS = ("collective", "single")


@dataclass(frozen=True)
class GaitParams:
    """One gait experiment: the scene, the wires, the gait and its timing."""

    scene: SceneParams = field(default_factory=SceneParams)
    wires: WireParams = field(default_factory=WireParams)
    gait: tuple[int, ...] = ROTATION
    """States of the cycle, bitmasks over limb slots."""
    period: float = 4.0
    """Seconds per gait cycle (the paper gives none; SMA cooling, tau_cool = 2.5 s, limits it)."""
    scenario: str = "collective"
    cycles: int = 120
    settle: float = 0.5
    """Seconds at rest under gravity before the first cycle."""
    gain_spread: float = 0.05
    """Relative spread (standard deviation) of the wires' force gains, drawn from the seed:
    the paper's inconsistent wire lengths."""
    seed: int = 0
    force_every: int = 2
    """Update the wire forces (their direction and the thermal lag) every this many steps."""

    def __post_init__(self):
        if self.scenario not in SCENARIOS:
            raise ParameterError("scenario", self.scenario, " or ".join(SCENARIOS))
        if not self.gait or any(not 0 <= s < 16 for s in self.gait):
            raise ParameterError("gait", self.gait, "a non-empty sequence of states in [0, 16)")
        check_range("period", self.period, 0.0, np.inf, lo_open=True, hi_open=True)
        check_range("settle", self.settle, 0.0, np.inf, hi_open=True)
        check_range("gain_spread", self.gain_spread, 0.0, 0.5)
        if self.cycles < 0:
            raise ParameterError("cycles", self.cycles, "[0, inf)")
        if self.force_every < 1:
            raise ParameterError("force_every", self.force_every, "[1, inf)")
        n, dt = len(self.gait), self.scene.timestep
        if self.period < n * dt:
            raise ParameterError("period", self.period, f"[{n} x timestep = {n * dt:g}, inf) s",
                                 f"each of the gait's {n} states is held for at least one physics step")


@dataclass(frozen=True)
class GaitResult:
    """Per-cycle series of a run (row 0 is the state after settling, row c after cycle c)."""

    names: tuple[str, ...]
    rows: tuple[str, ...]
    lock_height: np.ndarray
    """(positions,) m."""
    slip: np.ndarray
    """(cycles + 1, positions) m."""
    lift: np.ndarray
    """(cycles + 1, positions) height of each tab above its slot, m."""
    poses: np.ndarray
    """(cycles + 1, modules, 3): x, y (m) and heading (rad) relative to rest."""
    disconnected_at: tuple[int | None, ...]
    """First cycle after which each position counted as disconnected, or None."""
    sim_seconds: float
    wall_seconds: float

    @property
    def slip_fraction(self) -> np.ndarray:
        return self.slip / self.lock_height

    @property
    def engagement(self) -> np.ndarray:
        return np.clip(1.0 - self.slip_fraction, 0.0, 1.0)

    def summary(self) -> dict:
        """JSON-ready numbers at the last cycle."""
        return {
            "cycles": len(self.slip) - 1,
            "positions": [
                {"name": n, "row": r, "slip_mm": float(self.slip[-1, j] * 1e3),
                 "slip_fraction": float(self.slip_fraction[-1, j]),
                 "max_slip_mm": float(self.slip[:, j].max() * 1e3),
                 "engagement": float(self.engagement[-1, j]),
                 "lift_mm": float(self.lift[-1, j] * 1e3),
                 "lock_height_mm": float(self.lock_height[j] * 1e3),
                 "disconnected_at_cycle": self.disconnected_at[j]}
                for j, (n, r) in enumerate(zip(self.names, self.rows))],
            "module_poses": [{"x_mm": float(p[0] * 1e3), "y_mm": float(p[1] * 1e3),
                              "heading_deg": float(np.degrees(p[2]))} for p in self.poses[-1]],
            "sim_seconds": self.sim_seconds,
            "wall_seconds": self.wall_seconds,
            "realtime_factor": self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else None,
        }


def state_limbs(state: int, limbs: int, docked_slot: int | None = None) -> np.ndarray:
    """Which of a module's `limbs` are heated in `state` (bit k: limb slot k); the docked limb idles."""
    on = np.array([(state >> k) & 1 for k in range(limbs)], bool)
    if docked_slot is not None:
        on[docked_slot] = False
    return on


def limb_mask(scene: Scene, params: GaitParams, module: int, state: int) -> np.ndarray:
    """Which limbs of `module` are heated in `state`: docked limbs idle, the passive module all off."""
    m = scene.modules[module]
    on = state_limbs(state, len(m.corners), m.docked_slot)
    if params.scenario == "single" and module == 1:
        on[:] = False
    return on


def state_currents(scene: Scene, params: GaitParams, states) -> np.ndarray:
    """Current of every wire, A, with module i in `states[i]`: the on-current on the limbs `limb_mask` heats."""
    on = np.concatenate([limb_mask(scene, params, i, s) for i, s in enumerate(states)])
    return np.where(on, params.wires.current, 0.0)


class Runner:
    """A scene, its wires and data, advanced state by state; `run` wraps it."""

    def __init__(self, params: GaitParams, scene: Scene | None = None):
        self.params = params
        self.scene = scene or build_pair(params.scene)
        rng = np.random.default_rng(params.seed)
        self.actuator = Actuator(self.scene, params.wires)
        self.actuator.gains = 1.0 + params.gain_spread * rng.standard_normal(len(self.actuator.wires))
        self.data = mujoco.MjData(self.scene.model)
        self.steps = 0
        """Physics steps since the last reset."""

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset: `steps` x timestep."""
        return self.steps * self.scene.model.opt.timestep

    def reset(self) -> None:
        """Back to rest: MuJoCo's initial state, cold wires, time 0 (the wire gains stay)."""
        mujoco.mj_resetData(self.scene.model, self.data)
        self.actuator.activation = np.zeros(len(self.actuator.wires))
        self.steps = 0

    def mask(self, state: int) -> np.ndarray:
        return np.concatenate([limb_mask(self.scene, self.params, i, state) for i in range(len(self.scene.modules))])

    def advance(self, seconds: float, state: int, on_step: Callable | None = None) -> None:
        """Hold `state` (the same state for every actuated module) for `seconds`."""
        self.drive(seconds, state_currents(self.scene, self.params, [state] * len(self.scene.modules)), on_step)

    def drive(self, seconds: float, currents: np.ndarray, on_step: Callable | None = None) -> None:
        """Hold the wire `currents` (A per wire, in actuator order, within [0, sma.max_current]) for `seconds`,
        rounded to whole physics steps.

        The wire forces and the thermal lag are updated every `force_every` steps, counted from this call,
        each update over the steps it stands for (the last one over those left). on_step: called with this
        runner after every physics step (e.g. a `sim_env.video.Recorder`).
        """
        m, d, dt = self.scene.model, self.data, self.scene.model.opt.timestep
        every = self.params.force_every
        n = int(round(seconds / dt))
        for i in range(n):
            if i % every == 0:
                self.actuator.step(d, currents, min(every, n - i) * dt)
            mujoco.mj_step(m, d)
            self.steps += 1
            if on_step is not None:
                on_step(self)

    def measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.array([slip(self.scene, self.data, p) for p in self.scene.positions])
        return s[:, 0], s[:, 1], poses(self.scene, self.data)


def run(params: GaitParams, scene: Scene | None = None, progress: bool = False,
        on_step: Callable | None = None) -> GaitResult:
    """Settle, then run `params.cycles` gait cycles; measure after settling and after every cycle.

    Each state ends at the physics step nearest its scheduled time, settle + k x period / states, so
    that holds that are not whole steps alternate between the nearest counts and the cycles keep the
    period. on_step: called with the runner after every physics step (`Runner.drive`).
    """
    t0 = time.perf_counter()
    r = Runner(params, scene)
    sc = r.scene
    r.advance(params.settle, 0, on_step)
    series = [r.measure()]
    hold_steps = params.period / len(params.gait) / sc.model.opt.timestep
    start, k = r.steps, 0
    cycles = range(params.cycles)
    if progress:
        from tqdm import tqdm

        cycles = tqdm(cycles, desc=f"gait {params.scenario}", unit="cycle", file=sys.stderr)
    for _ in cycles:
        for state in params.gait:
            k += 1
            r.advance((start + round(k * hold_steps) - r.steps) * sc.model.opt.timestep, state, on_step)
        series.append(r.measure())
    slips = np.array([s[0] for s in series])
    lifts = np.array([s[1] for s in series])
    radius = sc.params.radius * 1e-3
    at = []
    for j, pos in enumerate(sc.positions):
        hit = [c for c in range(len(slips)) if disconnected(slips[c, j], lifts[c, j], pos, radius)]
        at.append(hit[0] if hit else None)
    return GaitResult(names=tuple(p.name for p in sc.positions), rows=tuple(p.row for p in sc.positions),
                      lock_height=np.array([p.lock_height for p in sc.positions]), slip=slips, lift=lifts,
                      poses=np.array([s[2] for s in series]), disconnected_at=tuple(at),
                      sim_seconds=r.time, wall_seconds=time.perf_counter() - t0)


def design_params(design=None, params: GaitParams = GaitParams()) -> tuple[GaitParams, dict]:
    """`params` with the male tabs' Young's modulus scaled by the lattice FEM (`models.interlock`).

    design: a `models.lattice.Design`, default the uniform one (the paper's initial X0 = A^+ b).
    One factor for all tabs: the mean of the upper and lower positions' (they differ by about 5%).
    """
    from models.interlock import tab_stiffness_scale
    from models.lattice import Design

    design = design or Design.uniform()
    per = {side: tab_stiffness_scale(design, side)["scale"] for side in ("upper", "lower")}
    scale = float(np.mean(list(per.values())))
    return replace(params, scene=replace(params.scene, tab_young_scale=scale)), {"design": str(design), **per,
                                                                                  "used": scale}


@lru_cache(maxsize=1)
def _default_params() -> GaitParams:
    return design_params()[0]


def params_from(effects: Mapping) -> GaitParams:
    """GaitParams from gait-level effects: ground_friction, interlock_stiffness_scale (on top of the
    lattice FEM's tab stiffness), period, current, cycles, scenario, seed (any subset; the rest default)."""
    known = {"ground_friction", "interlock_stiffness_scale", "period", "current", "cycles", "scenario", "seed"}
    unknown = set(effects) - known
    if unknown:
        raise ParameterError("effects", sorted(unknown), ", ".join(sorted(known)))
    p = _default_params()
    scene = p.scene
    if "ground_friction" in effects:
        scene = replace(scene, ground_friction=float(effects["ground_friction"]))
    if "interlock_stiffness_scale" in effects:
        scene = replace(scene, tab_young_scale=scene.tab_young_scale * float(effects["interlock_stiffness_scale"]))
    wires = replace(p.wires, current=float(effects["current"])) if "current" in effects else p.wires
    extra = {k: effects[k] for k in ("period", "cycles", "scenario", "seed") if k in effects}
    return replace(p, scene=scene, wires=wires, **extra)


def slip_series(effects: Mapping) -> np.ndarray:
    """The model for calibration: gait-level effects -> slip (cycles, positions) in mm.

    Pure: the same effects give the same array (MuJoCo is deterministic on one
    machine; the wire gains come from the seed). Row c is the slip after cycle c + 1.
    """
    key = tuple(sorted((k, v) for k, v in dict(effects).items()))
    return _slip_series(key).copy()


@lru_cache(maxsize=16)
def _slip_series(key: tuple) -> np.ndarray:
    res = run(params_from(dict(key)))
    return res.slip[1:] * 1e3
