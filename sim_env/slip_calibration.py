"""The gait's slip series as a calibration model: gait-level effects, cached runs, synthetic data.

`GaitSlipModel` is one "model" of `models.calibration`: a callable from the
gait effects of `models.effects.GAIT_REGISTRY` ("effect.param" -> value) to
the slip (mm) at the measured positions after the measured cycles, run by
`sim_env.gait.slip_series` at the file's scenario, period and current.
Runs are cached per process (`series`); MuJoCo is deterministic on one
machine, so a repeated evaluation costs nothing.

The model's own error: a real pair's wire force gains are unknown (5 %
spread, `GaitParams.gain_spread`), and the model runs one draw of them (its
`seed`). At the baseline the slip at `gain_seeds` other seeds minus the
model's is what another draw would change; its RMS per value is added to
the measurement's sigma in quadrature, and the differences themselves are
the engine's `systematic` realisations, which widen the fitted intervals.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from models.calibration import Observations
from models.effects import GAIT_REGISTRY, check_values, read_config
from models.errors import ParameterError
from models.measurement import MeasurementError
from models.slip_measurement import SlipMeasurement
from sim_env.gait import params_from, slip_series
from sim_env.scene import build_pair

GAIN_SEEDS = 3  # other draws of the wire gains that estimate the model's own error
DATA_GAIN_SEED = 1000  # synthetic data draw their wire gains from this + their noise seed: never the model's
SETTING = {"ground_friction.mu": "ground_friction", "interlock_stiffness_scale.scale": "interlock_stiffness_scale",
           "gait_period.period_s": "period"}
"""Effect parameter -> the `sim_env.gait.params_from` setting it is."""


_RUNS: dict[tuple, np.ndarray] = {}
"""Slip series per run without its cycle count -> the longest series run: a run's first cycles are those of
any longer run with the same settings (the gait measures after every cycle), so shorter requests slice it."""


def series(settings: dict) -> np.ndarray:
    """Slip (cycles, positions), mm, of a `params_from` settings dict (cached per process, read-only)."""
    cycles = int(settings["cycles"])
    key = tuple(sorted((k, v) for k, v in settings.items() if k != "cycles"))
    if key not in _RUNS or len(_RUNS[key]) < cycles:
        out = slip_series(settings)
        out.flags.writeable = False
        _RUNS[key] = out
    return _RUNS[key][:cycles]


@lru_cache(maxsize=1)
def position_names() -> tuple[str, ...]:
    """The docking positions of the gait's pair, in the order of `slip_series`' columns."""
    return tuple(p.name for p in build_pair(params_from({}).scene).positions)


def gait_effects(period: float) -> tuple:
    """`GAIT_REGISTRY` with gait_period off at the measurement's commanded `period` (s)."""
    p = next(e for e in GAIT_REGISTRY if e.name == "gait_period").params[0]
    lo, hi = p.bounds
    if not lo <= period <= hi:
        raise MeasurementError("gait.period_s", f"{period!r}; the gait model takes periods in [{lo}, {hi}] s")
    return tuple(replace(e, params=(replace(p, off=float(period)),)) if e.name == "gait_period" else e
                 for e in GAIT_REGISTRY)


def run_settings(values: dict, effects, *, scenario: str, cycles: int, period: float, current: float,
                 seed: int) -> dict:
    """The `params_from` settings of a run: the gait's, and the effect values checked against `effects`
    (values at their off value are omitted, so that equal runs share a cache entry)."""
    off = {f"{e.name}.{p.name}": p.off for e in effects for p in e.params}
    s = {"scenario": scenario, "cycles": int(cycles), "period": float(period), "current": float(current),
         "seed": int(seed)}
    s.update({SETTING[k]: float(x) for k, x in check_values(dict(values), effects).items() if x != off[k]})
    return s


@dataclass(frozen=True)
class SlipConfig:
    """The user's gait model: the wire-gain draw it runs, how many others estimate its error, effects on."""

    seed: int = 0
    """Seed of the model's wire force gains (`GaitParams.seed`)."""
    gain_seeds: int = GAIN_SEEDS
    """Other seeds (seed + 1 ...) run at the baseline for the model's own error; 0: none (exact gains)."""
    effects: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.gain_seeds < 0:
            raise ParameterError("gain_seeds", self.gain_seeds, "[0, inf)")

    @classmethod
    def from_toml(cls, path) -> "SlipConfig":
        """Read `[model] seed, gain_seeds` and `[effects.NAME] PARAM = VALUE` tables (gait effects)."""
        model, effects = read_config(path, ("seed", "gain_seeds"), GAIT_REGISTRY)
        return cls(seed=int(model.get("seed", 0)), gain_seeds=int(model.get("gain_seeds", GAIN_SEEDS)),
                   effects=effects)


class GaitSlipModel:
    """The slip of a measurement predicted by the MuJoCo gait, for `models.calibration`.

    predict(values) -> (cycles x positions,) slip, mm, for 'effect.param' gait effects on top of the
    configured baseline. `observations` gives the layout (site: position, condition: cycle), the measured
    slip and its uncertainty with the model's own error in quadrature.
    """

    def __init__(self, data: SlipMeasurement, config: SlipConfig = SlipConfig()):
        self.data, self.config = data, config
        self.effects = gait_effects(data.period)
        names = position_names()
        for j, n in enumerate(data.positions):
            if n not in names:
                raise MeasurementError(f"positions[{j}].name", f"{n!r}; the gait's positions are {names}")
        self.columns = [names.index(n) for n in data.positions]
        self.rows = [c - 1 for c in data.cycles]
        f0 = self.predict({})
        draws = [self.predict({}, seed=config.seed + k) - f0 for k in range(1, config.gain_seeds + 1)]
        self.systematic = np.array(draws) if draws else None
        """(gain_seeds, n) slip at other wire-gain draws minus the model's, mm: the engine's systematic draws."""
        self.model_error = np.sqrt(np.mean(self.systematic**2, axis=0)) if draws else np.zeros_like(f0)
        """(n,) one-sigma model error of each value, mm: the RMS of the draws."""
        sig = np.broadcast_to(data.sigma[None, :], data.slip.shape).ravel()
        k, m = len(data.cycles), len(data.positions)
        self.observations = Observations(
            values=data.slip.ravel(), sigma=np.sqrt(sig**2 + self.model_error**2),
            site=np.tile(np.array(data.positions), k), condition=np.repeat([f"cycle {c}" for c in data.cycles], m),
            component=np.full(k * m, "slip"))

    def settings(self, values: dict, seed: int | None = None) -> dict:
        """The run of effect values on top of the configured ones, at the model's seed or another."""
        d = self.data
        return run_settings({**self.config.effects, **values}, self.effects, scenario=d.scenario,
                            cycles=max(d.cycles), period=d.period, current=d.current,
                            seed=self.config.seed if seed is None else seed)

    def fields(self, values: dict, seed: int | None = None) -> np.ndarray:
        """(cycles, positions) slip, mm, at the measured cycles and positions."""
        return series(self.settings(values, seed))[np.ix_(self.rows, self.columns)]

    def predict(self, values: dict, seed: int | None = None) -> np.ndarray:
        return self.fields(values, seed).ravel()


def synthesize_slip(values: dict, *, scenario: str = "collective", cycles: int = 4, noise_mm: float = 0.05,
                    seed: int = 0, period: float = 4.0, current: float | None = None,
                    gain_seed: int | None = None) -> SlipMeasurement:
    """A slip measurement made by the gait with hidden effects, another draw of wire gains, and noise.

    The wire gains come from `gain_seed` (default DATA_GAIN_SEED + seed), a draw the model never runs; the
    slip is read with noise (noise_mm, one sigma) after every cycle. The file records the commanded period
    and current and the noise level, never the effects.
    """
    current = params_from({}).wires.current if current is None else float(current)
    truth = series(run_settings(values, gait_effects(period), scenario=scenario, cycles=cycles, period=period,
                                current=current, seed=DATA_GAIN_SEED + seed if gain_seed is None else gain_seed))
    rng = np.random.default_rng(seed)
    names = position_names()
    return SlipMeasurement(scenario=scenario, period=float(period), current=current,
                           cycles=tuple(range(1, cycles + 1)), positions=names,
                           slip=truth + rng.normal(0.0, noise_mm, truth.shape),
                           sigma=np.full(len(names), float(noise_mm)),
                           notes=f"synthetic: {cycles} cycles, slip noise {noise_mm:g} mm (seed {seed}), "
                                 f"wire gains of another draw than the model's")
