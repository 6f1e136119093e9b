"""The bridge against the simulated board: the gait's channel sequence, the coil limits, the watchdog,
every failure a clear error with the outputs off and the log intact, stop-all on every way out."""

import json
import os
import threading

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
    # the latch alone: no cool-down after a forced off (test_a_coil_forced_off_stays_off_for_its_cool_down)
    with Bridge.open("sim", log, board=board, limits=Limits(max_on_time=0.7, min_off_time=0.0)) as bridge:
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


def test_a_coil_forced_off_stays_off_for_its_cool_down(tmp_path):
    """A controller that answers a forced off with 0 and then on again, every 0.1 s: without the cool-down
    the coil had run 4 s with no gap (the physics review); with it, no on-interval is longer than
    max_on_time, and every forced off is followed by min_off_time off."""
    log, board = tmp_path / "s.jsonl", _board()
    limits = Limits(max_on_time=2.0, min_off_time=2.5, max_duty=1.0)
    on = np.zeros(8)
    on[2] = 1.0
    with Bridge.open("sim", log, board=board, limits=limits) as bridge:
        for _ in range(100):
            if bridge.apply(on)[2] == 0:
                bridge.apply(np.zeros(8))
                bridge.apply(on)
            bridge.hold(0.1)
    ch2 = [(t, ma[2]) for t, ma in _sets(board)]
    switches = [(t, ma) for (t, ma), (_, prev) in zip(ch2, [(0, 0)] + ch2) if ma != prev]
    assert switches == [(pytest.approx(t), ma) for t, ma in [(0, 1000), (2.0, 0), (4.5, 1000), (6.5, 0), (9.0, 1000)]]
    refused = [e for e in _events(log, "limit") if e["action"] == "refused"]
    # the command still on after a forced off (the latch), then on again after its 0 (the cool-down)
    assert {e["limit"] for e in refused} == {"latched", "min_off_time"}
    assert max(e["off_for"] for e in refused if e["limit"] == "min_off_time") < 2.5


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


def test_stop_all_never_raises_whatever_the_port_raises(tmp_path):
    """A port failing with something that is no link error (pyserial raises ValueError, e.g., on some
    closed-port paths): the caller gets that error, and the stop-all and close after it do not raise."""
    log, board = tmp_path / "s.jsonl", _board()

    def broken(data):
        raise ValueError("I/O operation on closed file")

    with pytest.raises(ValueError, match="closed file"):
        with Bridge.open("sim", log, board=board) as bridge:
            bridge.port.write = broken
            bridge.apply([0, 0.5, 0, 0, 0, 0, 0, 0])
    stop = _events(log, "stop_all")[-1]
    assert not stop["confirmed"] and stop["error"].startswith("ValueError")
    assert read_log(log)[-1]["event"] == "close" and not bridge.port.is_open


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


def test_a_port_unplugged_mid_play_is_a_port_error_and_the_session_still_closes(tmp_path):
    """A pulled USB-serial adapter, on a real pyserial port: the write fails (a PortError), and the stop-all
    after it must neither raise (pyserial's flush of a hung-up tty raises termios.error, not an OSError)
    nor keep the log and the port open."""
    board, log, unplug = SimulatedBoard(clock=WallClock(), watchdog=5.0), tmp_path / "s.jsonl", threading.Event()
    with serve_pty(board, unplug=unplug) as device:
        bridge = Bridge.open(device, log, timeout=0.5)
        timer = threading.Timer(0.3, unplug.set)
        timer.start()
        with pytest.raises(PortError, match="failed"):
            with bridge:
                bridge.play(period=0.8, cycles=20)  # 16 s: the unplug at 0.3 s ends it however slow the machine
        timer.join()
    events = [e["event"] for e in _events(log)]
    assert events[-3:] == ["error", "stop_all", "close"], events
    stop = _events(log, "stop_all")[-1]
    assert not stop["confirmed"] and "PortError" in stop["error"]
    assert bridge.summary()["final_all_off"] is False and not bridge.port.is_open
    assert read_log(log)[-1]["event"] == "close"  # the log was closed after its last line


def test_a_reply_with_a_valid_crc_but_a_short_payload_is_a_frame_error_and_retried(tmp_path):
    class ShortAck(SimulatedBoard):
        short = 0

        def _ack(self, f, now):
            if self.short:
                self.short -= 1
                return p.encode(f.seq, p.Type.ACK, b"\x01\x00\x00")  # flags and half an uptime
            return super()._ack(f, now)

    board, log = ShortAck(clock=VirtualClock()), tmp_path / "s.jsonl"
    with Bridge.open("sim", log, board=board) as bridge:
        board.short = 1
        assert bridge.apply([0, 0, 0.5, 0, 0, 0, 0, 0])[2] == 0.5  # retried once, then acknowledged
        assert bridge.counts["retries"] == 1
        board.short = 10
        with pytest.raises(FrameError, match="malformed ACK"):
            bridge.apply([0, 0, 0.3, 0, 0, 0, 0, 0])
        board.short = 0
    assert _events(log, "stop_all")[-1]["confirmed"] and board.all_off


@pytest.mark.parametrize("fault, error", [("corrupt_request", "FrameError"), ("corrupt_length", "NoReply")])
def test_a_frame_corrupted_on_its_way_to_the_board_is_sent_again(tmp_path, fault, error):
    """A bad CRC is answered NAK BAD_CRC, a bad length not at all: either way the SET is sent again."""
    log, board = tmp_path / "s.jsonl", _board()
    with Bridge.open("sim", log, board=board) as bridge:
        board.inject(fault)
        assert bridge.apply([0, 0, 0.5, 0, 0, 0, 0, 0])[2] == 0.5
        summary = bridge.summary()
    assert summary["retries"] == 1 and [e["error"] for e in _events(log, "retry")] == [error]
    assert [ma for _, ma in _sets(board)] == [(0, 0, ON, 0, 0, 0, 0, 0)], "acted on once, when it arrived whole"


def test_a_board_that_reports_other_currents_than_commanded_is_a_fault(tmp_path):
    class Stuck(SimulatedBoard):
        def _set(self, f, now):
            reply = super()._set(f, now)
            self.current_ma[2] = 0  # channel 2's driver does not follow
            return self._ack(f, now) if p.decode(reply).type == p.Type.ACK else reply

    log, board = tmp_path / "s.jsonl", Stuck(clock=VirtualClock())
    with pytest.raises(BoardFault, match=r"reports currents \[0, 0, 0, 0, 0, 0, 0, 0\] mA; commanded \[0, 0, 500"):
        with Bridge.open("sim", log, board=board) as bridge:
            bridge.apply([0, 0, 0.5, 0, 0, 0, 0, 0])
    assert _events(log, "stop_all")[-1]["confirmed"]


def test_a_reply_to_another_sequence_number_is_unexpected(tmp_path):
    class Late(SimulatedBoard):
        def _ack(self, f, now):
            return super()._ack(p.Frame((f.seq - 1) % 256, f.type), now)  # the reply to the frame before

    board, log = Late(clock=VirtualClock()), tmp_path / "s.jsonl"
    with pytest.raises(UnexpectedReply, match=r"expected ACK seq (\d+), got ACK seq (?!\1)"):
        Bridge.open("sim", log, board=board)


def test_stop_all_does_not_take_a_stale_reply_for_its_own(tmp_path):
    """A reply still in the port's input from an interrupted command (an ACK with a coil on) must be
    flushed: taken for STOP_ALL's, it would report the coil on after a stop-all that acted."""
    log, board = tmp_path / "s.jsonl", _board()
    with Bridge.open("sim", log, board=board) as bridge:
        bridge.apply([0, 0, 0.5, 0, 0, 0, 0, 0])
        stale = p.encode(bridge._seq, p.Type.ACK, p.pack_ack(p.ARMED, 0, [0, 0, ON, 0, 0, 0, 0, 0], [0.0] * 8))
        bridge.port._rx += stale
        assert bridge.stop_all("test")
    assert board.all_off


def test_hold_refuses_a_time_that_is_not_a_finite_duration(tmp_path):
    with Bridge.open("sim", tmp_path / "s.jsonl", board=_board()) as bridge:
        for bad in (float("nan"), -1.0, float("inf")):
            with pytest.raises(ParameterError, match="seconds"):
                bridge.hold(bad)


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
