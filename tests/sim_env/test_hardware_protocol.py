"""The serial protocol and the simulated board: CRC and framing, the board's answers, watchdog and thermal lag."""

import numpy as np
import pytest

from models.sma import SMAParams
from sim_env.hardware import SimulatedBoard, VirtualClock
from sim_env.hardware import protocol as p


def _random_frames(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        payload = rng.integers(0, 256, rng.integers(0, 64)).astype(np.uint8).tobytes()
        yield int(rng.integers(0, 256)), p.Type(rng.choice([t.value for t in p.Type])), payload


def test_crc_is_ccitt_false():
    assert p.crc16(b"123456789") == 0x29B1  # the catalogued check value of CRC-16/CCITT-FALSE


def test_encode_decode_round_trip():
    for seq, type_, payload in _random_frames(300):
        f = p.decode(p.encode(seq, type_, payload))
        assert (f.seq, f.type, f.payload) == (seq, type_, payload)


def test_every_single_bit_flip_is_detected():
    for seq, type_, payload in _random_frames(40, seed=1):
        raw = p.encode(seq, type_, payload)
        for bit in range(8 * len(raw)):
            bad = bytearray(raw)
            bad[bit // 8] ^= 1 << (bit % 8)
            with pytest.raises(p.FrameError):
                p.decode(bytes(bad))


def test_payloads_round_trip():
    assert p.unpack_set(p.pack_set({3: 500, 0: 0, 7: 1000})) == {0: 0, 3: 500, 7: 1000}
    info = p.unpack_info(p.pack_info((1, 2), 8, 1000, 500))
    assert info == {"version": [1, 2], "channels": 8, "max_current_ma": 1000, "watchdog_ms": 500}
    ack = p.unpack_ack(p.pack_ack(p.ARMED, 1234, [0, 250], [0.0, 0.5]))
    assert ack["armed"] and not ack["tripped"] and ack["uptime_ms"] == 1234 and ack["current_ma"] == [0, 250]
    assert ack["activation"] == pytest.approx([0.0, 0.5], abs=1 / 65535)
    assert p.unpack_nak(p.pack_nak(p.Error.OVER_LIMIT, 5)) == {"code": 5, "error": "OVER_LIMIT", "detail": 5}


def _ask(board, seq, type_, payload=b"", now=0.0):
    return p.decode(board.receive(p.encode(seq, type_, payload), now))


def test_board_refuses_until_hello_and_answers_every_frame():
    board = SimulatedBoard()
    nak = _ask(board, 1, p.Type.SET, p.pack_set({0: 100}))
    assert nak.type == p.Type.NAK and p.unpack_nak(nak.payload)["error"] == "DISARMED"
    info = _ask(board, 2, p.Type.HELLO, p.pack_version(p.VERSION))
    assert info.type == p.Type.INFO and info.seq == 2 and p.unpack_info(info.payload)["channels"] == 8
    for payload, error in ((p.pack_set({8: 100}), "BAD_CHANNEL"), (p.pack_set({0: 1001}), "OVER_LIMIT"),
                           (b"\x00\x01", "BAD_LENGTH")):
        f = _ask(board, 3, p.Type.SET, payload)
        assert p.unpack_nak(f.payload)["error"] == error
    assert board.all_off, "a refused SET changes nothing"
    assert p.unpack_nak(_ask(board, 4, 0x42).payload)["error"] == "BAD_TYPE"
    bad = bytearray(p.encode(5, p.Type.STATE))
    bad[-1] ^= 0x80
    f = p.decode(board.receive(bytes(bad), 0.0))
    assert f.seq == 5 and p.unpack_nak(f.payload)["error"] == "BAD_CRC"
    ack = _ask(board, 6, p.Type.SET, p.pack_set({2: 300}))
    assert ack.type == p.Type.ACK and p.unpack_ack(ack.payload)["current_ma"][2] == 300


def test_board_finds_frames_split_and_after_garbage():
    board = SimulatedBoard()
    raw = b"\x00\x13\xa5" + p.encode(9, p.Type.HELLO, p.pack_version(p.VERSION))
    assert board.receive(raw[:6], 0.0) == b""
    assert p.decode(board.receive(raw[6:], 0.0)).seq == 9


def test_watchdog_switches_off_exactly_at_its_timeout():
    board = SimulatedBoard(watchdog=0.5)
    _ask(board, 0, p.Type.HELLO, p.pack_version(p.VERSION), now=0.6)
    _ask(board, 1, p.Type.SET, p.pack_set({1: 800}), now=1.0)
    board.update(1.49)
    assert not board.all_off, "still inside the timeout"
    board.update(3.0)
    assert board.all_off and not board.armed and board.tripped
    assert board.history[-1] == (1.5, "watchdog", (0,) * 8)
    ack = p.unpack_ack(_ask(board, 2, p.Type.STATE, now=3.0).payload)
    assert ack["tripped"] and not ack["armed"]


def test_thermal_lag_follows_the_first_order_closed_form():
    sma = SMAParams()
    board = SimulatedBoard(sma=sma, watchdog=60.0)
    _ask(board, 0, p.Type.HELLO, p.pack_version(p.VERSION))
    _ask(board, 1, p.Type.SET, p.pack_set({0: 1000}))
    board.update(1.2)
    assert board.activation[0] == pytest.approx(1 - np.exp(-1.2 / sma.tau_heat), rel=1e-12)
    hot = board.activation[0]
    _ask(board, 2, p.Type.STOP_ALL, now=1.2)
    board.update(3.7)
    assert board.activation[0] == pytest.approx(hot * np.exp(-2.5 / sma.tau_cool), rel=1e-12)


def test_faults_act_on_the_chosen_replies():
    clock = VirtualClock()
    board = SimulatedBoard(clock=clock)
    hello = p.encode(0, p.Type.HELLO, p.pack_version(p.VERSION))
    board.inject("drop", after=1)
    board.inject("corrupt", after=2)
    board.inject("unexpected", after=3)
    assert p.decode(board.receive(hello, 0.0)).type == p.Type.INFO
    assert board.receive(p.encode(1, p.Type.SET, p.pack_set({0: 10})), 0.0) == b""
    assert board.current_ma[0] == 10, "a dropped reply does not undo the command"
    with pytest.raises(p.FrameError):
        p.decode(board.receive(p.encode(2, p.Type.STATE), 0.0))
    assert p.decode(board.receive(p.encode(3, p.Type.STATE), 0.0)).type == p.Type.INFO
    assert p.decode(board.receive(p.encode(4, p.Type.STATE), 0.0)).type == p.Type.ACK
    board.inject("silent")
    assert all(board.receive(p.encode(5 + i, p.Type.STATE), 0.0) == b"" for i in range(5))
    with pytest.raises(ValueError, match="valid: drop"):
        board.inject("fire")


def test_a_hello_of_another_major_version_disarms_the_board_and_switches_it_off():
    board = SimulatedBoard(watchdog=0.5)
    _ask(board, 0, p.Type.HELLO, p.pack_version(p.VERSION))
    _ask(board, 1, p.Type.SET, p.pack_set({3: 800}))
    info = _ask(board, 2, p.Type.HELLO, p.pack_version((p.VERSION[0] + 1, 0)), now=0.1)
    assert info.type == p.Type.INFO and not board.armed
    assert board.all_off and board.history[-1] == (0.1, "disarmed", (0,) * 8)


def test_a_corrupted_length_costs_one_frame_and_a_stop_all_behind_it_acts():
    """LEN 0 of a HEARTBEAT read as 128 (bit 7 flipped): longer than any request, so no frame starts there,
    and every frame behind it is answered (it had swallowed 17 frames, 4 STOP_ALLs among them, until the
    watchdog tripped)."""
    board = SimulatedBoard(watchdog=0.5)
    _ask(board, 0, p.Type.HELLO, p.pack_version(p.VERSION))
    _ask(board, 1, p.Type.SET, p.pack_set({2: 500}))
    bad = bytearray(p.encode(2, p.Type.HEARTBEAT))
    bad[4] ^= 0x80
    assert board.receive(bytes(bad), 0.01) == b""
    answered = [_ask(board, seq, p.Type.HEARTBEAT, now=0.02 * seq).seq for seq in range(3, 6)]
    assert answered == [3, 4, 5] and board.current_ma[2] == 500
    assert _ask(board, 6, p.Type.STOP_ALL, now=0.2).type == p.Type.ACK and board.all_off
    assert not [e for e in board.events if e["event"] == "watchdog"]
    # A corrupted CRC: NAK BAD_CRC, and the frame right behind it in the same write is answered too.
    both = bytearray(p.encode(7, p.Type.STATE))
    both[-1] ^= 0x01
    replies = board.receive(bytes(both) + p.encode(8, p.Type.STATE), 0.3)
    first = p.decode(replies[:p.HEADER + replies[4] + 2])
    assert p.unpack_nak(first.payload)["error"] == "BAD_CRC"
    assert p.decode(replies[p.HEADER + replies[4] + 2:]).seq == 8
    # LEN 0 read as 4: the bad frame takes the first bytes of the one behind it; the scan resumes inside it.
    short = bytearray(p.encode(9, p.Type.STATE))
    short[4] ^= 0x04
    replies = board.receive(bytes(short) + p.encode(10, p.Type.STATE), 0.4)
    n = p.HEADER + replies[4] + 2
    assert p.unpack_nak(p.decode(replies[:n]).payload)["error"] == "BAD_CRC"
    assert p.decode(replies[n:]).seq == 10


def test_frames_with_a_bad_crc_do_not_feed_the_watchdog_and_hello_clears_its_trip():
    board = SimulatedBoard(watchdog=0.5)
    _ask(board, 0, p.Type.HELLO, p.pack_version(p.VERSION))
    _ask(board, 1, p.Type.SET, p.pack_set({1: 800}))
    for k in range(1, 10):  # a bad frame every 0.1 s for 0.9 s
        bad = bytearray(p.encode(1 + k, p.Type.HEARTBEAT))
        bad[-1] ^= 0x01
        board.receive(bytes(bad), 0.1 * k)
    assert board.all_off and board.tripped and board.history[-1] == (0.5, "watchdog", (0,) * 8)
    _ask(board, 20, p.Type.HELLO, p.pack_version(p.VERSION), now=1.0)
    ack = p.unpack_ack(_ask(board, 21, p.Type.STATE, now=1.0).payload)
    assert ack["armed"] and not ack["tripped"]


def test_faults_on_the_host_frames_act_on_the_chosen_frames():
    board = SimulatedBoard()
    _ask(board, 0, p.Type.HELLO, p.pack_version(p.VERSION))
    board.inject("corrupt_request", after=1)
    board.inject("corrupt_length", after=2)
    assert _ask(board, 1, p.Type.STATE).type == p.Type.ACK
    assert p.unpack_nak(_ask(board, 2, p.Type.STATE).payload)["error"] == "BAD_CRC"
    assert board.receive(p.encode(3, p.Type.STATE), 0.0) == b""  # no frame start: nothing to answer
    assert _ask(board, 4, p.Type.STATE).seq == 4
    assert [e["kind"] for e in board.events if e["event"] == "fault"] == ["corrupt_request", "corrupt_length"]
