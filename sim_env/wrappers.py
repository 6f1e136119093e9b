"""Wrappers of the docked-module env: bang-bang limb states instead of currents."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from models.errors import ParameterError
from sim_env.gait import state_currents


class LimbStates(gym.ActionWrapper):
    """On/off limbs: one gait state per module, mapped to currents with the gait's rules.

    Action: `MultiDiscrete([16, 16])` for the pair: module i's state is a bitmask over its limb slots
    (bit k heats limb k), as in `sim_env.gait`. `sim_env.gait.state_currents` turns the states into
    wire currents: the gait's on-current (`params.wires.current`, A) on the heated limbs, 0 elsewhere;
    the docked limbs stay idle and, in the 'single' scenario, module 1 is passive. Holding the rotation
    gait's states (`[s, s]` for s in `sim_env.gait.ROTATION`) therefore reproduces `sim_env.gait.run`.
    States outside [0, 2^limbs) raise ParameterError.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._sizes = np.array([2 ** len(m.corners) for m in env.unwrapped.scene.modules])
        self.action_space = spaces.MultiDiscrete(self._sizes)

    def action(self, action) -> np.ndarray:
        states = np.asarray(action)
        if states.shape != self._sizes.shape or not np.issubdtype(states.dtype, np.integer) \
                or (states < 0).any() or (states >= self._sizes).any():
            raise ParameterError("action", np.asarray(action).tolist(),
                                 f"one integer state in [0, {self._sizes[0]}) per module, shape {self._sizes.shape}")
        base = self.env.unwrapped
        return state_currents(base.scene, base.params, [int(s) for s in states])
