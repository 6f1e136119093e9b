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
