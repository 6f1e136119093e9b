"""The registries of effects the calibration models can switch on: the docking model's and the gait's.

Each effect is a named mechanism with parameters (unit, "off" value, bounds)
and a one-line physical description. `models.docking_calibration` applies
`REGISTRY` to the docking FEM, `sim_env.slip_calibration` applies
`GAIT_REGISTRY` to the MuJoCo gait; `models.calibration` fits them without
knowing what they mean. Parameter values are addressed as "effect.param".

The two registries are apart because their models are: a docking diagnosis
over gait effects would fit parameters the FEM cannot feel (zero
sensitivity, infinite intervals) and widen the Bonferroni correction of
every docking claim, and the reverse for the gait.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Param:
    """One parameter of an effect."""

    name: str
    unit: str
    off: float
    """The value at which the effect is absent."""
    bounds: tuple[float, float]
    step: float
    """Finite-difference step of its sensitivity: large enough to stand above the remeshing noise."""
    discrete: bool = False
    """True for an on/off switch (values `off` or `bounds[1]` only)."""
    scan: int = 0
    """Points of a scan across the bounds before the local fit (0: none), for a response that is not
    monotone: geometry that moves the lattice's features past markers that stay where they are."""

    def __post_init__(self):
        lo, hi = self.bounds
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"parameter {self.name!r}: bounds = {self.bounds} is invalid; "
                             "valid: finite, lower < upper")
        if not lo <= self.off <= hi:
            raise ValueError(f"parameter {self.name!r}: off = {self.off} is invalid; valid range: [{lo}, {hi}]")
        if not (np.isfinite(self.step) and self.step > 0):
            raise ValueError(f"parameter {self.name!r}: step = {self.step} is invalid; valid range: (0, inf)")


@dataclass(frozen=True)
class Effect:
    """A candidate effect: name, description, parameters; kind 'physics' or 'measurement' (the camera)."""

    name: str
    description: str
    params: tuple[Param, ...]
    kind: str = "physics"

    def keys(self) -> list[str]:
        return [f"{self.name}.{p.name}" for p in self.params]


REGISTRY: tuple[Effect, ...] = (
    Effect("beam_thickness", "lattice beams thicker (or thinner) than the model's 0.95 mm, e.g. mould tolerance",
           (Param("offset_mm", "mm", 0.0, (-0.3, 0.3), 0.1),)),
    Effect("shell_thickness", "shell between the lattice top and the tab's free end thicker than 1.5 mm "
                              "(the lattice sits that much lower)",
           (Param("offset_mm", "mm", 0.0, (-0.5, 0.5), 0.2, scan=11),)),
    Effect("sma_gain", "every SMA wire pulls harder or softer than F = 0.18 I L (coil batch, temperature)",
           (Param("gain", "1", 1.0, (0.5, 1.5), 0.1),)),
    Effect("wire_imbalance", "the two wires' forces differ (inconsistent wire lengths): lower x (1+d), upper x (1-d) "
                             "in conductance",
           (Param("d", "1", 0.0, (-0.5, 0.5), 0.1),)),
    Effect("wire_shift", "the upper wire left its routing channel: its load point on the sides moved up (+) or down",
           (Param("dy_mm", "mm", 0.0, (-2.0, 1.5), 0.5),)),
    Effect("wire_tilt", "the upper wire left its routing channel on one side: its left anchor moved up (+) or "
                        "down the side, its right one stayed (the paper's reversed buckling of the top edge)",
           (Param("dy_mm", "mm", 0.0, (-2.0, 1.5), 0.5),)),
    Effect("stiffening", "material stiffens beyond Neo-Hookean: Yeoh C20 with C10 kept",
           (Param("c20_mpa", "MPa", 0.0, (0.0, 0.3), 0.05),)),
    Effect("plane_strain", "the module's thickness acts as plane strain (compressible, nu = 0.45) "
                           "instead of incompressible plane stress",
           (Param("on", "1", 0.0, (0.0, 1.0), 1.0, discrete=True),)),
    Effect("gravity", "in-plane gravity on the specimen (it stands or hangs instead of lying flat), in g",
           (Param("gx_g", "g", 0.0, (-1.0, 1.0), 0.5), Param("gy_g", "g", 0.0, (-1.0, 1.0), 0.5))),
    Effect("substrate_friction", "the specimen lies on a table: Coulomb friction of its weight resists sliding",
           (Param("mu", "1", 0.0, (0.0, 2.0), 0.5),)),
    Effect("camera_scale", "the camera's mm-per-pixel scale is off: measured displacements scaled by (1 + s)",
           (Param("s", "1", 0.0, (-0.2, 0.2), 0.02),), kind="measurement"),
    Effect("camera_rotation", "the camera is rotated against the tab frame: measured displacements rotated",
           (Param("angle_deg", "deg", 0.0, (-10.0, 10.0), 1.0),), kind="measurement"),
    Effect("camera_offset", "the marker frame moved between the reference and the loaded images",
           (Param("dx_mm", "mm", 0.0, (-1.0, 1.0), 0.05), Param("dy_mm", "mm", 0.0, (-1.0, 1.0), 0.05)),
           kind="measurement"),
)

GAIT_REGISTRY: tuple[Effect, ...] = (
    Effect("ground_friction", "the modules' Coulomb friction on the ground differs from the scene's 0.8 "
                              "(another surface, dust, a skin on the silicone)",
           (Param("mu", "1", 0.8, (0.3, 1.5), 0.2),)),
    Effect("interlock_stiffness_scale", "the male tabs are stiffer (> 1) or softer than the lattice FEM says "
                                        "(lattice made thicker or thinner, another silicone batch)",
           (Param("scale", "1", 1.0, (0.3, 3.0), 0.5),)),
    Effect("gait_period", "the limbs cycled at another period than the one recorded (controller timing); "
                          "off: the recorded period, 4 s unless the file says otherwise",
           (Param("period_s", "s", 4.0, (2.0, 8.0), 0.5),)),
)
"""Gait-level effects of `sim_env.slip_calibration.GaitSlipModel` (its gait_period is off at the file's period)."""

BY_NAME = {e.name: e for e in REGISTRY}
PARAMS = {f"{e.name}.{p.name}": p for e in REGISTRY for p in e.params}


class EffectError(ValueError):
    """An unknown effect or parameter, or a value outside its bounds; the message names it."""


def parse_assignment(text: str, registry=REGISTRY) -> dict[str, float]:
    """'NAME=VALUE' (one-parameter effect) or 'NAME.PARAM=VALUE' -> {'name.param': value}, checked."""
    if "=" not in text:
        raise EffectError(f"--effect {text!r}: expected NAME=VALUE or NAME.PARAM=VALUE")
    key, value = text.split("=", 1)
    try:
        v = float(value)
    except ValueError:
        raise EffectError(f"--effect {text!r}: value {value!r} is not a number") from None
    name, _, param = key.partition(".")
    return check_values({resolve_key(name, param, registry): v}, registry)


def resolve_key(name: str, param: str = "", registry=REGISTRY) -> str:
    """The full 'effect.param' key of an effect (and parameter, optional for one-parameter effects)."""
    by_name = {e.name: e for e in registry}
    if name not in by_name:
        raise EffectError(f"effect {name!r} is unknown; valid: {', '.join(by_name)}")
    eff = by_name[name]
    if not param:
        if len(eff.params) != 1:
            raise EffectError(f"effect {name!r} has parameters {[p.name for p in eff.params]}; "
                              f"give NAME.PARAM=VALUE")
        param = eff.params[0].name
    if param not in [p.name for p in eff.params]:
        raise EffectError(f"effect {name!r} has no parameter {param!r}; valid: {[p.name for p in eff.params]}")
    return f"{name}.{param}"


def check_values(values: dict[str, float], registry=REGISTRY) -> dict[str, float]:
    """Raise EffectError for an unknown key or a value outside its parameter's bounds."""
    params = {f"{e.name}.{p.name}": p for e in registry for p in e.params}
    for key, v in values.items():
        if key not in params:
            raise EffectError(f"parameter {key!r} is unknown; valid: {', '.join(params)}")
        p = params[key]
        lo, hi = p.bounds
        if not lo <= v <= hi:
            raise EffectError(f"{key} = {v} is outside its bounds [{lo}, {hi}] {p.unit}")
        if p.discrete and v not in (p.off, hi):
            raise EffectError(f"{key} = {v}: an on/off switch takes {p.off} or {hi}")
    return dict(values)


def read_config(path, model_keys: tuple[str, ...], registry=REGISTRY) -> tuple[dict, dict[str, float]]:
    """A model config (TOML): its `[model]` table (only `model_keys`) and its checked effect values
    from `[effects.NAME] PARAM = VALUE` tables -> ({key: value}, {'name.param': value})."""
    data = tomllib.loads(Path(path).read_text())
    unknown = set(data) - {"model", "effects"}
    if unknown:
        raise ValueError(f"model config {path}: unknown table {sorted(unknown)[0]!r}; valid: [model], [effects.NAME]")
    model = data.get("model", {})
    bad = set(model) - set(model_keys)
    if bad:
        raise ValueError(f"model config {path}: [model] has unknown key {sorted(bad)[0]!r}; "
                         f"valid: {', '.join(model_keys)}")
    values = {}
    for name, table in data.get("effects", {}).items():
        if not isinstance(table, dict):
            raise ValueError(f"model config {path}: effects.{name} must be a table of PARAM = VALUE")
        for param, v in table.items():
            values[f"{name}.{param}"] = float(v)
    return model, check_values(values, registry)


def describe(registry=REGISTRY) -> list[dict]:
    """A registry, JSON-ready (the `calibrate effects` contract)."""
    return [{"name": e.name, "kind": e.kind, "description": e.description,
             "params": [{"name": p.name, "unit": p.unit, "off": p.off, "bounds": list(p.bounds),
                         "discrete": p.discrete} for p in e.params]} for e in registry]
