"""The two registry effects the quick (linear) model cannot resolve, hidden and found on the default model.

Gravity bends the tab, which linear triangles lock in (at the markers 0.011 mm on the quick model against
0.027 mm on the default quadratic one), and the shell offset remeshes the whole tab, whose noise on the quick
model is larger than the offset's signal. Here the data come from the default data mesh (quadratic, 0.8 mm),
the model is the default (quadratic, 1.0 mm), two levels below the snap (`DATA_CURRENTS`) at the benchmark's
0.01 mm noise. The two diagnoses share their baseline and sensitivities in this process (workers=1).
"""

import functools

import pytest

from models.calibration import Calibration
from models.docking_calibration import DATA_CURRENTS, DockingMarkerModel, ModelConfig, synthesize
from puzzlebot.benchmarks.calibration import REALISTIC, SWEEP_NOISE

from calibration_checks import assert_found  # tests/models/calibration_checks.py

pytestmark = pytest.mark.heavy(seconds=150)


@functools.cache
def _diagnose(name: str) -> dict:
    data = synthesize(REALISTIC[name], noise_mm=SWEEP_NOISE, seed=1, currents=DATA_CURRENTS)
    return Calibration(DockingMarkerModel(data, ModelConfig()), workers=1).diagnose()


@pytest.mark.parametrize("name", ["gravity", "shell_thickness"])
def test_a_hidden_effect_is_found_on_the_default_model(name):
    assert_found(_diagnose(name), name, REALISTIC[name])
