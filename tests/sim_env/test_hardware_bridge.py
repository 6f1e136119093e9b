"""The bridge against the simulated board: the gait's channel sequence, the coil limits, the watchdog,
every failure a clear error with the outputs off and the log intact, stop-all on every way out."""

import json
import os

import numpy as np
import pytest

from models.errors import ParameterError
from sim_env.hardware import (BoardFault, Bridge, ChannelMap, FrameError, Limits, NoReply, PortError, SimulatedBoard,
                              UnexpectedReply, VersionMismatch, VirtualClock, WallClock, read_log, replay,
                              serve_pty)
from sim_env.hardware import protocol as p
from sim_env.hardware.bridge import pair_docked

ON = 500  # mA: the gait model's 0.5 A
# The rotation gait (limb 0, 1, 2, 3 in turn) on the gait scene's pair, channel 4 m + k for limb k of module m:
# module 0's limb 0 and module 1's limb 1 are docked and idle.
ROTATION_MA = [
    (0, 0, 0, 0, ON, 0, 0, 0),
    (0, ON, 0, 0, 0, 0, 0, 0),
    (0, 0, ON, 0, 0, 0, ON, 0),
    (0, 0, 0, ON, 0, 0, 0, ON),
]


def _board(**kw):
    return SimulatedBoard(clock=VirtualClock(), **kw)


def _sets(board):
    return [(t, ma) for t, source, ma in board.history if source == "set"]


def _events(path, name=None):
    return [e for e in read_log(path) if e["dir"] == "event" and (name is None or e["event"] == name)]


def test_pair_docked_slots_are_the_gait_scenes():
    from sim_env.scene import build_pair

    assert pair_docked() == tuple(m.docked_slot for m in build_pair().modules) == (0, 1)


def test_gait_plays_the_rotation_channel_sequence(tmp_path):
    board = _board()
    with Bridge.open("sim", tmp_path / "s.jsonl", board=board) as bridge:
        summary = bridge.play(period=4.0, cycles=3, current=0.5)
    sets = _sets(board)
    assert [ma for _, ma in sets] == ROTATION_MA * 3
    assert [t for t, _ in sets] == pytest.approx(np.arange(12.0))
    assert board.history[-1][1:] == ("stop_all", (0,) * 8) and board.history[-1][0] == pytest.approx(12.0)
    assert summary["final_all_off"] and summary["retries"] == 0 and summary["frames_sent"] == summary["replies"]
    assert not any(e["event"] == "watchdog" for e in board.events), "the heartbeat kept the watchdog fed"


def test_single_scenario_keeps_the_passive_module_off(tmp_path):
    board = _board()
    with Bridge.open("sim", tmp_path / "s.jsonl", board=board, channel_map=ChannelMap(passive=(1,))) as bridge:
        bridge.play(cycles=1)
    assert [ma for _, ma in _sets(board)] == [(0,) * 8, (0, ON) + (0,) * 6, (0, 0, ON) + (0,) * 5,
                                               (0, 0, 0, ON) + (0,) * 4]


def test_every_logged_frame_is_its_raw_bytes(tmp_path):
    log = tmp_path / "s.jsonl"
    with Bridge.open("sim", log, board=_board()) as bridge:
        bridge.play(cycles=1)
    frames = [e for e in read_log(log) if e["dir"] in ("tx", "rx")]
    assert len(frames) == 2 * bridge.counts["frames_sent"]
    for e in frames:
        f = p.decode(bytes.fromhex(e["hex"]))
        assert (f.seq, f.name, p.fields(f)) == (e["seq"], e["type"], e["fields"])
    assert [e["dir"] for e in frames[:2]] == ["tx", "rx"] and frames[0]["type"] == "HELLO"


def test_current_over_the_limit_is_clamped_and_logged(tmp_path):
    log, board = tmp_path / "s.jsonl", _board()
    per_channel = (1.0, 1.0, 1.0, 1.0, 0.2, 1.0, 1.0, 1.0)
    with Bridge.open("sim", log, board=board, limits=Limits(max_current=per_channel)) as bridge:
        bridge.play(cycles=1, current=0.5)
        big = bridge.apply([0, 0, 0, 0, 0, 0, 5.0, 0])
    assert [ma for _, ma in _sets(board)][0] == (0, 0, 0, 0, 200, 0, 0, 0)
    assert _sets(board)[-1][1] == (0,) * 6 + (1000, 0) and big[6] == 1.0
    clamps = [e for e in _events(log, "limit") if e["action"] == "clamped"]
    assert [(e["channel"], e["requested"], e["applied"]) for e in clamps] == [(4, 0.5, 0.2), (6, 5.0, 1.0)]
    assert bridge.counts["clamped"] == 2


def test_host_limit_above_the_board_maximum_is_cut_to_it(tmp_path):
    board = _board()
    with Bridge.open("sim", tmp_path / "s.jsonl", board=board, limits=Limits(max_current=3.0)) as bridge:
        bridge.apply([0, 2.0, 0, 0, 0, 0, 0, 0])
        assert board.current_ma[1] == board.max_ma == 1000
    assert not any(e["event"] == "nak" for e in board.events)


def test_host_limit_is_capped_by_what_the_protocol_carries():
    assert Limits(max_current=65.535).max_current == 65.535
    with pytest.raises(ParameterError, match=r"max_current = 65.536 is invalid; valid range: \[0.0, 65.535\]"):
        Limits(max_current=65.536)


def _sent_ma(path):
    return [[e["fields"]["current_ma"][str(c)] for c in range(8)] for e in read_log(path) if e.get("type") == "SET"]


def test_the_milliamps_sent_never_exceed_the_limit(tmp_path):
    # A limit between two whole mA: the clamp sends the mA below it, an under-limit command its nearest mA.
    log, board = tmp_path / "s.jsonl", _board()
    with Bridge.open("sim", log, board=board, limits=Limits(max_current=0.9996)) as bridge:
        bridge.apply([0, 0.9996, 5.0, 0.4996, 0, 0, 0, 0])
        assert board.current_ma[1:4].tolist() == [999, 999, 500]
    assert bridge.counts["clamped"] == 1, "only 5 A was above the limit"
    # Any limit, any request (dry run: no board maximum), and limits typed to the mA are sent to the mA.
    rng = np.random.default_rng(0)
    limits, requests = rng.uniform(0, 65.535, (50, 8)), rng.uniform(0, 70, (50, 8))
    limits[:25] = np.round(limits[:25], 3)
    requests[:25] = 70.0  # all clamped
    for i, (limit, request) in enumerate(zip(limits, requests)):
        path = tmp_path / f"d{i}.jsonl"
        with Bridge.open(None, path, limits=Limits(max_current=tuple(limit))) as bridge:
            bridge.apply(request)
        sent = np.array(_sent_ma(path)[-1])
        if i < 25:  # float64 has 1.001 * 1000 = 1000.9999999999999; 1.001 A is still 1001 mA
            assert np.array_equal(sent, np.where(bridge.map.idle, 0, np.round(limit * 1000)))
        else:
            applied = np.where(bridge.map.idle, 0, np.minimum(request, limit)) * 1000
            assert np.all(sent <= limit * 1000) and np.all(np.abs(sent - applied) < 1)


def test_bad_actions_are_refused_before_anything_is_sent(tmp_path):
    log, board = tmp_path / "s.jsonl", _board()
    with Bridge.open("sim", log, board=board) as bridge:
        before = len(board.history)
        shape = r"action shape = \({}\) is invalid; valid range: \(8,\) or \(2, 4\)"
        for action, name in (([0, 0.1, float("nan"), 0, 0, 0, 0, 0], r"action\[2\]"),
                             ([0, 0.1, 0, -0.3, 0, 0, 0, 0], r"action\[3\]"), ([0.1] * 7, shape.format("7,")),
                             (np.full((4, 2), 0.1), shape.format("4, 2")), (np.full((2, 2, 2), 0.1),
                                                                          shape.format("2, 2, 2"))):
            with pytest.raises(ParameterError, match=name):
                bridge.apply(action)
        assert len(board.history) == before
        applied = bridge.apply(np.full((2, 4), 0.3))
    assert applied.tolist() == [0, 0.3, 0.3, 0.3, 0.3, 0, 0.3, 0.3], "docked limbs idle"
    idle = [e for e in _events(log, "limit") if e["limit"] == "idle_limb"]
    assert [e["limb"] for e in idle] == [0, 5]
    assert [e["limb"] for e in _events(log, "limit") if e["limit"] == "range"] == [2, 3]


def test_a_refused_nan_or_inf_is_logged_as_standard_json(tmp_path):
    def not_standard(constant):
        raise AssertionError(f"{constant} is not standard JSON")

    log = tmp_path / "s.jsonl"
    with Bridge.open("sim", log, board=_board()) as bridge:
        for bad in ("nan", "inf", "-inf"):
            with pytest.raises(ParameterError, match=r"action\[2\]"):
                bridge.apply([0, 0, float(bad), 0, 0, 0, 0, 0])
    entries = [json.loads(line, parse_constant=not_standard) for line in log.read_text().splitlines()]
    assert [e["requested"] for e in entries if e.get("limit") == "range"] == ["nan", "inf", "-inf"]


def test_on_time_beyond_the_maximum_is_forced_off_and_latched(tmp_path):
    log, board = tmp_path / "s.jsonl", _board()
    with Bridge.open("sim", log, board=board, limits=Limits(max_on_time=0.7)) as bridge:
        bridge.play(period=4.0, cycles=1)
        on = [0, 0.4, 0, 0, 0, 0, 0, 0]
        t0 = bridge.clock.now()
        bridge.apply(on)
        bridge.hold(1.0)
        assert bridge.apply(on)[1] == 0.0, "forced off stays off while the command stays on"
        bridge.apply(np.zeros(8))
        assert bridge.apply(on)[1] == 0.4, "a new switch-on after the command went to 0"
    offs = [t for t, ma in _sets(board) if not any(ma)]
    assert offs[:5] == pytest.approx([0.7, 1.7, 2.7, 3.7, t0 + 0.7])
    forced = [e for e in _events(log, "limit") if e["action"] == "forced_off"]
    assert len(forced) == 7 and all(e["limit"] == "max_on_time" for e in forced)
    assert all(e["on_for"] == pytest.approx(0.7) for e in forced)
    assert [e["limit"] for e in _events(log, "limit") if e["action"] == "refused"] == ["latched"]


def test_duty_cycle_beyond_the_maximum_forces_off_and_refuses(tmp_path):
    # 30% of 10 s: 3 s of on-time in any 10 s window.
    log, board = tmp_path / "s.jsonl", _board(watchdog=1.0)
    limits = Limits(max_on_time=10.0, max_duty=0.3, duty_window=10.0)
    on, off = [0, 0, 0.5, 0, 0, 0, 0, 0], np.zeros(8)
    with Bridge.open("sim", log, board=board, limits=limits) as bridge:
        for _ in range(3):  # on 1.2 s, off 0.3 s: the window fills at t = 1.2 + 1.2 + 0.6 = 3.6
            bridge.apply(on)
            bridge.hold(1.2)
            bridge.apply(off)
            bridge.hold(0.3)
        assert bridge.apply(on)[2] == 0.0, "t = 4.5: the window holds 3 s already"
        bridge.hold(6.0)
        bridge.apply(off)
        assert bridge.apply(on)[2] == 0.5, "t = 10.5: [0, 0.5] has left the window, 2.5 s in it"
        bridge.hold(3.0)
    ch2 = [(t, ma[2]) for t, ma in _sets(board)]
    switches = [(t, ma) for (t, ma), (_, prev) in zip(ch2, [(0, 0)] + ch2) if ma != prev]
    # By hand, from 10.5 with 2.5 s in the window: level to 11.2 (the old [0.5, 1.2] leaves as fast as new
    # on-time comes), 2.8 s at 11.5 (the gap [1.2, 1.5] leaves), level to 12.7 ([1.5, 2.7] leaves), then the
    # gap [2.7, 3.0] leaves and the window is full at 12.9.
    assert switches == [(pytest.approx(t), ma) for t, ma in
                        [(0, ON), (1.2, 0), (1.5, ON), (2.7, 0), (3.0, ON), (3.6, 0), (10.5, ON), (12.9, 0)]]
    duty = [(e["action"], round(e["t"], 6)) for e in _events(log, "limit") if e["limit"] == "max_duty"]
    assert duty == [("forced_off", 3.6), ("refused", 4.5), ("forced_off", 12.9)]


def test_a_host_that_stops_heartbeating_is_switched_off_by_the_watchdog(tmp_path):
    log, board = tmp_path / "s.jsonl", _board(watchdog=0.5)
    with pytest.raises(BoardFault, match="watchdog tripped"):
        with Bridge.open("sim", log, board=board, limits=Limits(max_on_time=60, max_duty=1.0)) as bridge:
            bridge.apply([0, 0.5, 0, 0, 0, 0, 0, 0])
            bridge.hold(30.0)  # heartbeats: the board stays on
            assert board.current_ma[1] == ON and not board.events
            last = bridge._last_tx
            bridge.clock.sleep(2.0)  # the host hangs: nothing is sent
            board.update(bridge.clock.now())
            assert board.all_off
            assert board.history[-1] == (last + 0.5, "watchdog", (0,) * 8), "off exactly at the timeout"
            bridge.heartbeat()
    events = _events(log)
    assert [e["event"] for e in events[-3:]] == ["error", "stop_all", "close"]
    assert events[-2]["confirmed"] and "watchdog tripped" in events[-3]["message"]


def test_missing_port_is_a_clear_error_and_logged(tmp_path):
    log = tmp_path / "s.jsonl"
    with pytest.raises(PortError, match="/dev/puzzlebot-no-such-port"):
        Bridge.open("/dev/puzzlebot-no-such-port", log)
    last = read_log(log)[-1]
    assert last["event"] == "error" and "/dev/puzzlebot-no-such-port" in last["message"]


@pytest.mark.parametrize("fault, count, error, match", [
    ("silent", 1, NoReply, r"no reply from 'sim' to SET seq \d+ within 0.1 s"),
    ("corrupt", 3, FrameError, r"corrupted reply from 'sim' to SET seq \d+: CRC 0x[0-9a-f]{4} does not match"),
    ("unexpected", 1, UnexpectedReply, r"unexpected reply from 'sim' to SET seq (\d+): expected ACK seq \1, got INFO"),
])
def test_link_failures_are_clear_errors_with_the_outputs_off(tmp_path, fault, count, error, match):
    log, board = tmp_path / "s.jsonl", _board()
    with pytest.raises(error, match=match):
        with Bridge.open("sim", log, board=board) as bridge:
            bridge.apply([0, 0, 0, 0.5, 0, 0, 0, 0])
            board.inject(fault, count=count)  # 3 corrupt replies outlast the 2 retries
            bridge.play(cycles=2)
    assert board.all_off and board.history[-1][1] == "stop_all"
    entries = read_log(log)  # every line parses
    events = [e for e in entries if e["dir"] == "event"]
    last = [e for e in events if e["event"] != "retry"][-3:]  # stop-all to a silent board retries too
    assert [e["event"] for e in last] == ["error", "stop_all", "close"]
    assert last[0]["error"] == error.__name__ and last[0]["message"] in str(last[2])
    assert last[1]["confirmed"] == (fault != "silent"), "a silent board cannot confirm; it still acted"
    retries = [e for e in events if e["event"] == "retry"]
    assert len(retries) == {"silent": 4, "corrupt": 2, "unexpected": 0}[fault]


def test_a_port_that_fails_mid_session_is_a_port_error_and_the_watchdog_switches_off(tmp_path):
    log, board = tmp_path / "s.jsonl", _board(watchdog=0.5)

    def unplugged(data):
        raise OSError(5, "Input/output error")

    with pytest.raises(PortError, match=r"port 'sim' failed during SET seq \d+: \[Errno 5\] Input/output error"):
        with Bridge.open("sim", log, board=board) as bridge:
            bridge.apply([0, 0.5, 0, 0, 0, 0, 0, 0])
            bridge.port.write = unplugged
            bridge.apply([0, 0, 0.5, 0, 0, 0, 0, 0])
    stop = _events(log, "stop_all")[-1]
    assert not stop["confirmed"] and "failed during STOP_ALL" in stop["error"]
    assert board.current_ma[1] == ON, "nothing reaches the board any more"
    board.update(bridge.clock.now() + 1.0)
    assert board.all_off and board.history[-1][1] == "watchdog", "its watchdog switches it off"


def test_error_and_stop_all_events_are_fsynced_once_written(tmp_path, monkeypatch):
    log, synced, fsync = tmp_path / "s.jsonl", [], os.fsync

    def recording(fd):
        fsync(fd)
        synced.append(json.loads(log.read_text().splitlines()[-1])["event"])  # what was on disk then

    monkeypatch.setattr(os, "fsync", recording)
    with Bridge.open("sim", log, board=_board()) as bridge:
        bridge.play(cycles=1)
    assert synced == ["stop_all"]
    board = _board()
    with pytest.raises(NoReply):
        with Bridge.open("sim", log, board=board) as bridge:
            board.inject("silent")
            bridge.apply([0, 0.5, 0, 0, 0, 0, 0, 0])
    assert synced == ["stop_all", "error", "stop_all"]


def test_one_lost_reply_is_retried_and_the_session_goes_on(tmp_path):
    log, board = tmp_path / "s.jsonl", _board()
    with Bridge.open("sim", log, board=board) as bridge:
        board.inject("drop")  # the reply to the first SET
        summary = bridge.play(cycles=1)
    assert summary["retries"] == 1 and summary["error"] is None and summary["final_all_off"]
    assert len(_events(log, "retry")) == 1
    assert [ma for _, ma in _sets(board)] == ROTATION_MA[:1] + ROTATION_MA, "the SET sent again, to the same effect"


@pytest.mark.parametrize("version, accepted", [((2, 0), False), ((1, 7), True)])
def test_a_board_of_another_major_version_is_refused(tmp_path, version, accepted):
    log, board = tmp_path / "s.jsonl", _board(version=version)
    if accepted:
        Bridge.open("sim", log, board=board).close()
        return
    with pytest.raises(VersionMismatch, match=r"protocol 2\.0, this host 1\.0"):
        Bridge.open("sim", log, board=board)
    assert not board.armed and board.all_off
    assert [e["event"] for e in _events(log)[-3:]] == ["error", "stop_all", "close"]


def test_keyboard_interrupt_in_the_play_loop_sends_stop_all(tmp_path):
    class Interrupted(VirtualClock):
        """Ctrl-C once, 5.3 s into the session."""

        def sleep(self, seconds):
            super().sleep(seconds)
            if self.t >= 5.3 and not getattr(self, "fired", False):
                self.fired = True
                raise KeyboardInterrupt

    log, board = tmp_path / "s.jsonl", SimulatedBoard(clock=Interrupted())
    with pytest.raises(KeyboardInterrupt):
        with Bridge.open("sim", log, board=board) as bridge:
            bridge.play(cycles=10)
    assert board.all_off and board.history[-1][1] == "stop_all" and board.history[-1][0] < 5.4
    stops = _events(log, "stop_all")
    assert stops[-1]["confirmed"] and stops[-1]["reason"] == "end of play"
    assert _events(log, "error")[-1]["error"] == "KeyboardInterrupt"


def test_the_bridge_runs_over_a_real_serial_port(tmp_path):
    # pyserial on a pseudo-terminal: the termios path of a USB serial adapter, the board in a thread.
    board = SimulatedBoard(clock=WallClock(), watchdog=5.0)
    with serve_pty(board) as device:
        with Bridge.open(device, tmp_path / "s.jsonl", timeout=2.0) as bridge:
            summary = bridge.play(period=0.2, cycles=2)
    assert [ma for _, ma in _sets(board)] == ROTATION_MA * 2
    assert summary["final_all_off"] and summary["retries"] == 0 and board.all_off


def test_a_real_port_refuses_a_sped_up_clock(tmp_path):
    with pytest.raises(ParameterError, match="time scale"):
        Bridge.open("/dev/ttyUSB0", tmp_path / "s.jsonl", clock=VirtualClock())


def test_dry_run_logs_the_frames_without_a_port(tmp_path):
    log = tmp_path / "s.jsonl"
    with Bridge.open(None, log) as bridge:
        summary = bridge.play(cycles=1)
    sets = [e for e in read_log(log) if e.get("type") == "SET"]
    assert [tuple(e["fields"]["current_ma"][str(c)] for c in range(8)) for e in sets] == ROTATION_MA
    assert all(e["dry_run"] for e in sets) and not any(e["dir"] == "rx" for e in read_log(log))
    assert summary["dry_run"] and summary["replies"] == 0


def test_log_reader_keeps_cut_off_lines_out_and_names_a_bad_one(tmp_path):
    log, cut = tmp_path / "s.jsonl", '{"t": 9.0, "dir": "tx", "ty'
    for current in (0.3, 0.4):
        with Bridge.open("sim", log, board=_board()) as bridge:
            bridge.play(cycles=1, current=current)
    n = len(read_log(log))
    with open(log, "a") as fh:
        fh.write(cut)  # the process died mid-write
    assert len(read_log(log)) == n
    with Bridge.open("sim", log, board=_board()) as bridge:  # the next session, appended
        bridge.play(cycles=1, current=0.5)
    lines = log.read_text().splitlines()
    assert lines[n] == cut and json.loads(lines[n + 1])["event"] == "open", "the new session starts on its own line"
    assert len(read_log(log)) == len(lines) - 1
    assert [replay(log, session=k).drive_effects()["current"] for k in range(3)] == [0.3, 0.4, 0.5]
    with open(log, "a") as fh:
        fh.write(cut + "\n" + json.dumps({"t": 1}) + "\n")  # not the end of a session: a bad line
    with pytest.raises(ValueError, match=rf"s.jsonl:{len(lines) + 1} is not a JSON line"):
        read_log(log)
