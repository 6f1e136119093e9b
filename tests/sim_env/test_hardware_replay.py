"""A session log replayed: per-channel current series, the drive for the gait model, engine observations."""

import numpy as np
import pytest

from models.calibration import error_summary
from models.sma import SMAParams
from sim_env.hardware import Bridge, SimulatedBoard, VirtualClock, replay


@pytest.fixture
def played(tmp_path):
    log, board = tmp_path / "s.jsonl", SimulatedBoard(clock=VirtualClock())
    with Bridge.open("sim", log, board=board) as bridge:
        bridge.play(period=4.0, cycles=3, current=0.4)
    return log, board


def test_replay_gives_the_commanded_and_read_back_series(played):
    log, board = played
    r = replay(log)
    # Every SET and STOP_ALL the board acted on, from the connect's stop-all to the end's.
    assert r.command_t.tolist() == pytest.approx([t for t, _, _ in board.history])
    assert np.array_equal(r.command, np.array([ma for _, _, ma in board.history]) / 1000)
    mid = np.arange(12) + 0.5  # the middle of every gait state
    assert np.array_equal(r.at(mid), r.command[1:-1])
    assert np.array_equal(r.expected, r.current), "the board followed every command"
    assert r.current.shape == r.activation.shape == (len(r.t), 8) and np.all(np.diff(r.t) >= 0)


def test_replayed_activation_is_the_coils_thermal_lag(played):
    r = replay(played[0])
    sma = SMAParams()
    # Channel 4 (module 1, limb 0) is on from 0 to 1 s at 0.4 A of the 1 A maximum.
    k = np.flatnonzero((r.t > 0) & (r.t < 1.0))
    expected = 0.4 * (1 - np.exp(-r.t[k] / sma.tau_heat))
    assert r.activation[k, 4] == pytest.approx(expected, abs=1 / 65535)


def test_drive_effects_are_what_the_hardware_applied(played):
    assert replay(played[0]).drive_effects() == {"current": 0.4, "period": 4.0, "cycles": 3}


def test_read_back_currents_are_engine_observations(played):
    r = replay(played[0])
    obs = r.observations(sigma=1e-3)
    assert len(obs.values) == r.current.size and obs.points[0] == ("ch0", f"{r.t[0]:.6f}s")
    assert error_summary(obs, r.expected.ravel())["max_error_mm"] == 0.0
    assert error_summary(obs, np.zeros(r.current.size))["max_error_mm"] == pytest.approx(0.4)


def test_replay_takes_the_last_session_of_an_appended_log(played, tmp_path):
    log, _ = played
    with Bridge.open("sim", log, board=SimulatedBoard(clock=VirtualClock())) as bridge:
        bridge.play(period=2.0, cycles=1, current=0.3)
    assert replay(log).drive_effects()["current"] == 0.3
    assert replay(log, session=0).drive_effects()["current"] == 0.4
