"""The serial protocol between the host and an SMA driver board, version 1.0.

Every message is one frame; every frame the host sends is answered by exactly
one frame (ACK with the board's state, INFO, or NAK with an error code).
Multi-byte integers are big-endian.

    offset  size  field
    0       2     SOF      0xA5 0x5A
    2       1     SEQ      sequence number, 0-255, chosen by the host; the reply echoes it
    3       1     TYPE     message type (below)
    4       1     LEN      payload length, 0-255
    5       LEN   PAYLOAD
    5+LEN   2     CRC      CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over SEQ, TYPE, LEN, PAYLOAD

Host to board:

    HELLO      0x01  major u8, minor u8         the host's protocol version; answered by INFO.
                                                A board whose major version matches arms itself.
    SET        0x02  (channel u8, current u16)+ set the current of one or more channels, mA
    STATE      0x03  -                          read back the state
    HEARTBEAT  0x04  -                          keep the watchdog fed (any valid frame does)
    STOP_ALL   0x05  -                          every output off; accepted armed or not

Board to host:

    INFO       0x81  major u8, minor u8, channels u8, max current u16 (mA), watchdog u16 (ms)
    ACK        0x82  flags u8, uptime u32 (ms), channels u8, then per channel:
                     current u16 (mA), activation u16 (0-65535 = cold-hot)
                     flags: bit 0 armed, bit 1 the watchdog has tripped since the last HELLO
    NAK        0x83  code u8, detail u8 (the offending channel, else 0)

A board is disarmed at power-up, after its watchdog trips and by a HELLO of
another major version (which also switches every output off): then it answers
SET with NAK DISARMED until the next HELLO. The watchdog trips when no valid
frame arrives within its timeout while the board is armed or any output is
on, and switches every output off. A frame with a bad CRC is answered with
NAK BAD_CRC and otherwise ignored (it does not feed the watchdog); the board
looks for the next frame from the byte after its SOF, and a header whose LEN
is longer than any request (a SET of every channel) is no frame start, so a
corrupted LEN cannot swallow the frames behind it. The host refuses a board whose major version differs from its
own; minor versions only add messages or fields at the end of a payload.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass
from enum import IntEnum

VERSION = (1, 0)
"""Protocol version (major, minor) spoken by this host and the simulated board."""
SOF = b"\xa5\x5a"
HEADER = 5
"""Bytes before the payload: SOF, SEQ, TYPE, LEN."""
MAX_PAYLOAD = 255
MAX_MA = 0xFFFF
"""The largest current a u16 mA field (SET, INFO, ACK) carries: 65.535 A."""


class Type(IntEnum):
    HELLO = 0x01
    SET = 0x02
    STATE = 0x03
    HEARTBEAT = 0x04
    STOP_ALL = 0x05
    INFO = 0x81
    ACK = 0x82
    NAK = 0x83


class Error(IntEnum):
    """NAK codes."""

    BAD_CRC = 1
    BAD_TYPE = 2
    BAD_LENGTH = 3
    BAD_CHANNEL = 4
    OVER_LIMIT = 5
    """A current above the board's own maximum (its hardware limit, independent of the host's)."""
    DISARMED = 6


ARMED, TRIPPED = 0x01, 0x02
"""ACK flag bits."""


class HardwareError(Exception):
    """A failure of the link to an SMA driver board; the message names the port and the frame."""


class PortError(HardwareError):
    """The port cannot be opened (missing device, bad URL, or pyserial not installed)."""


class NoReply(HardwareError):
    """The board did not answer a frame within the reply timeout."""


class FrameError(HardwareError):
    """A reply that is not a well-formed frame: bad start, truncated, or a CRC mismatch."""


class UnexpectedReply(HardwareError):
    """A well-formed reply of the wrong type or sequence number."""


class BoardFault(HardwareError):
    """The board refused a frame (NAK), reports a tripped watchdog, or disagrees with the command."""


class VersionMismatch(HardwareError):
    """The board speaks another major version of the protocol."""


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of `data` (check value 0x29B1 for b'123456789')."""
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass(frozen=True)
class Frame:
    """One decoded frame."""

    seq: int
    type: int
    payload: bytes = b""

    def encode(self) -> bytes:
        body = bytes([self.seq, self.type, len(self.payload)]) + self.payload
        return SOF + body + struct.pack(">H", crc16(body))

    @property
    def name(self) -> str:
        return Type(self.type).name if self.type in Type._value2member_map_ else f"0x{self.type:02x}"


def encode(seq: int, type_: Type, payload: bytes = b"") -> bytes:
    """The bytes of one frame."""
    if not 0 <= seq <= 255:
        raise ValueError(f"seq = {seq} is invalid; valid range: [0, 255]")
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes is invalid; valid range: [0, {MAX_PAYLOAD}]")
    return Frame(seq, int(type_), bytes(payload)).encode()


def decode(raw: bytes) -> Frame:
    """The frame in `raw` (exactly one frame); FrameError naming what is wrong."""
    if raw[:2] != SOF:
        raise FrameError(f"frame does not start with {SOF.hex()}: {raw.hex()}")
    if len(raw) < HEADER + 2 or len(raw) != HEADER + raw[4] + 2:
        raise FrameError(f"frame of {len(raw)} bytes is truncated or too long: {raw.hex()}")
    body, (crc,) = raw[2:-2], struct.unpack(">H", raw[-2:])
    if crc16(body) != crc:
        raise FrameError(f"CRC 0x{crc:04x} does not match the computed 0x{crc16(body):04x}: {raw.hex()}")
    return Frame(raw[2], raw[3], bytes(raw[HEADER:-2]))


# Payloads: pack for the sender, unpack to plain fields for the receiver and the log.

def pack_version(version: tuple[int, int]) -> bytes:
    return bytes(version)


def pack_set(currents_ma: dict[int, int]) -> bytes:
    return b"".join(struct.pack(">BH", c, ma) for c, ma in sorted(currents_ma.items()))


def unpack_set(payload: bytes) -> dict[int, int]:
    if not payload or len(payload) % 3:
        raise ValueError(f"SET payload of {len(payload)} bytes; expected a multiple of 3")
    return {c: ma for c, ma in struct.iter_unpack(">BH", payload)}


def pack_info(version: tuple[int, int], channels: int, max_ma: int, watchdog_ms: int) -> bytes:
    return struct.pack(">BBBHH", *version, channels, max_ma, watchdog_ms)


def unpack_info(payload: bytes) -> dict:
    major, minor, channels, max_ma, watchdog_ms = struct.unpack(">BBBHH", payload[:7])
    return {"version": [major, minor], "channels": channels, "max_current_ma": max_ma, "watchdog_ms": watchdog_ms}


def pack_ack(flags: int, uptime_ms: int, currents_ma, activation) -> bytes:
    head = struct.pack(">BIB", flags, uptime_ms & 0xFFFFFFFF, len(currents_ma))
    return head + b"".join(struct.pack(">HH", ma, round(a * 65535)) for ma, a in zip(currents_ma, activation))


def unpack_ack(payload: bytes) -> dict:
    flags, uptime_ms, n = struct.unpack(">BIB", payload[:6])
    per = list(struct.iter_unpack(">HH", payload[6:6 + 4 * n]))
    if len(per) != n:
        raise ValueError(f"ACK payload of {len(payload)} bytes is short for {n} channels")
    return {"armed": bool(flags & ARMED), "tripped": bool(flags & TRIPPED), "uptime_ms": uptime_ms,
            "current_ma": [p[0] for p in per], "activation": [p[1] / 65535 for p in per]}


def pack_nak(code: Error, detail: int = 0) -> bytes:
    return bytes([int(code), detail])


def unpack_nak(payload: bytes) -> dict:
    code = payload[0]
    name = Error(code).name if code in Error._value2member_map_ else f"0x{code:02x}"
    return {"code": code, "error": name, "detail": payload[1] if len(payload) > 1 else 0}


_FIELDS = {Type.HELLO: lambda p: {"version": list(p[:2])},
           Type.SET: lambda p: {"current_ma": {str(c): ma for c, ma in unpack_set(p).items()}}, Type.INFO: unpack_info,
           Type.ACK: unpack_ack, Type.NAK: unpack_nak}


def fields(frame: Frame) -> dict:
    """The decoded payload of `frame` as plain JSON-ready fields ({} when it has none or is malformed)."""
    unpack = _FIELDS.get(frame.type)
    if unpack is None or not frame.payload:
        return {}
    try:
        return unpack(frame.payload)
    except (ValueError, struct.error, IndexError):
        return {"malformed": frame.payload.hex()}
