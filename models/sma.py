"""Shape-memory-alloy actuators: force from current and length, the current divider, the thermal lag.

The paper's characterisation (section III-B): F = k x current x free length,
with k = 0.18; units are not stated, and the reading used here is newtons,
amperes and millimetres (k in N / (A mm)). Parallel wires share the supply
current by the current-divider law with each branch's resistance
proportional to its length (plus an optional lead resistance), which makes
the forces of parallel wires equal unless leads are added (NOTES.md 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.errors import ParameterError, check_range


@dataclass(frozen=True)
class SMAParams:
    """One SMA coil type and its drive."""

    k: float = 0.18
    """Force per current per free length, N / (A mm)."""
    resistance_per_length: float = 0.05
    """Electrical resistance of the coil per mm of free length, ohm / mm."""
    lead_resistance: float = 0.0
    """Resistance in series with each wire (leads, crimps), ohm."""
    max_current: float = 1.0
    """Safe maximum current of one wire, A (drivers and the env clip to it)."""
    tau_heat: float = 0.6
    """Time constant of the first-order lag while heating, s."""
    tau_cool: float = 2.5
    """Time constant while cooling (slower: SMA cools by convection), s."""

    def __post_init__(self):
        for name in ("k", "resistance_per_length", "max_current", "tau_heat", "tau_cool"):
            check_range(name, getattr(self, name), 0.0, np.inf, lo_open=True, hi_open=True)
        check_range("lead_resistance", self.lead_resistance, 0.0, np.inf, hi_open=True)


def wire_currents(total_current: float, lengths, params: SMAParams = SMAParams(), gains=None) -> np.ndarray:
    """Current in each of parallel wires of free `lengths` (mm) sharing `total_current` (A).

    gains: optional per-wire conductance factors (1 = nominal), for wires whose
    resistance differs from the nominal one (e.g. inconsistent lengths).
    """
    lengths = np.asarray(lengths, dtype=float)
    if not np.all((lengths > 0) & np.isfinite(lengths)):
        raise ParameterError("wire lengths", lengths.tolist(), "(0, inf) mm")
    check_range("current", total_current, 0.0, np.inf, hi_open=True)
    if gains is not None:
        gains = np.asarray(gains, dtype=float)
        if gains.shape not in ((), lengths.shape) or not np.all((gains > 0) & np.isfinite(gains)):
            raise ParameterError("gains", gains.tolist(), f"one or {len(lengths)} conductance factors in (0, inf)")
    resistance = params.resistance_per_length * lengths + params.lead_resistance
    conductance = (1.0 / resistance) * (1.0 if gains is None else gains)
    return total_current * conductance / conductance.sum()


def wire_forces(total_current: float, lengths, params: SMAParams = SMAParams(), gains=None) -> np.ndarray:
    """Tension (N) of each parallel wire: F_k = k I_k L_k."""
    lengths = np.asarray(lengths, dtype=float)
    return params.k * wire_currents(total_current, lengths, params, gains) * lengths


def thermal_step(activation: np.ndarray, command: np.ndarray, dt: float, params: SMAParams = SMAParams()) -> np.ndarray:
    """One exact step of the first-order lag of the wires' activation (0 cold .. 1 fully hot).

    command: the activation the present current would reach (current / max, clipped to [0, 1]).
    Heating and cooling have their own time constants.
    """
    activation = np.asarray(activation, dtype=float)
    command = np.clip(np.asarray(command, dtype=float), 0.0, 1.0)
    tau = np.where(command > activation, params.tau_heat, params.tau_cool)
    return command + (activation - command) * np.exp(-dt / tau)
