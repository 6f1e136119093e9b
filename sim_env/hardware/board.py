"""A simulated SMA driver board that speaks the protocol, with the coils' thermal lag, a watchdog and faults.

The board is a state machine fed with bytes (`receive(data, now)` returns the
reply bytes), so it can sit behind any transport:

- `SimPort` (used for `--port sim` and `--port loop://`): an in-process object
  with the part of pyserial's `Serial` API the bridge uses (read, write,
  timeout, in_waiting, reset_input_buffer, close). The board answers inside
  `write`, and a read that finds nothing waits its timeout on the injected
  clock, so under a `VirtualClock` a 120-cycle session or a "board does not
  answer" test takes no wall time. pyserial's own `loop://` echoes the host's
  bytes back to itself and cannot hold a board, which is why the URL maps here.
- `serve_pty`: a thread serving the board on a pseudo-terminal pair, opened by
  the host with a real `serial.Serial`, to exercise pyserial's termios path.
  Measured (docs/hardware.md): a heartbeat round trip takes about 50 us in
  process and 160 us over the pty; a timeout there costs real time, so the
  fault and watchdog tests use `SimPort` and virtual time.

Outputs change only by SET, STOP_ALL, the watchdog and a disarming HELLO; every change is recorded
in `history` as (time, source, currents in mA). Activation follows
`models.sma.thermal_step` with the current over the board's maximum as command.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import tty
from dataclasses import dataclass

import numpy as np

from models.sma import SMAParams, thermal_step
from sim_env.hardware import protocol as p
from sim_env.hardware.clock import VirtualClock, WallClock

FAULTS = ("drop", "corrupt", "unexpected", "silent", "corrupt_request", "corrupt_length")
"""Replies: drop: the reply is lost (the command still acts); corrupt: one bit of the reply flipped;
unexpected: an INFO frame instead of the reply; silent: no reply to anything from then on.
Host frames, on their way in: corrupt_request: one bit of the CRC flipped (answered NAK BAD_CRC);
corrupt_length: bit 7 of LEN flipped (no frame start: no answer)."""
_REQUEST_FAULTS = ("corrupt_request", "corrupt_length")
_REPLY_FAULTS = tuple(k for k in FAULTS if k not in _REQUEST_FAULTS)


@dataclass
class _Fault:
    kind: str
    after: int
    count: float


class SimulatedBoard:
    """An SMA driver board: `channels` current outputs, the coils' thermal lag, a watchdog, injectable faults."""

    def __init__(self, channels: int = 8, sma: SMAParams = SMAParams(), watchdog: float = 0.5,
                 version: tuple[int, int] = p.VERSION, clock=None):
        self.channels, self.sma, self.watchdog, self.version = channels, sma, watchdog, tuple(version)
        self.clock = clock or VirtualClock()
        self.max_ma = round(sma.max_current * 1000)
        self.current_ma = np.zeros(channels, int)
        self.activation = np.zeros(channels)
        self.armed = self.tripped = False
        self.history: list[tuple[float, str, tuple[int, ...]]] = []
        self.events: list[dict] = []
        self._boot = self._t = self.clock.now()
        self._last_rx: float | None = None
        self._rx = bytearray()
        self._faults: list[_Fault] = []
        self._lock = threading.Lock()

    @property
    def all_off(self) -> bool:
        return not self.current_ma.any()

    def inject(self, kind: str, after: int = 0, count: float = 1) -> None:
        """Apply fault `kind` to `count` replies, starting with the reply to the frame `after` frames from now."""
        if kind not in FAULTS:
            raise ValueError(f"fault = {kind!r} is invalid; valid: {', '.join(FAULTS)}")
        self._faults.append(_Fault(kind, after, float("inf") if kind == "silent" else count))

    def update(self, now: float) -> None:
        """Advance the coils' thermal state and the watchdog to `now`."""
        with self._lock:
            self._advance(now)

    def receive(self, data: bytes, now: float) -> bytes:
        """Take bytes from the host at time `now`; return the bytes of the replies."""
        with self._lock:
            self._advance(now)
            self._rx += self._corrupt(bytes(data))
            out = bytearray()
            while (raw := self._next_frame()) is not None:
                out += self._fault(self._answer(raw, now))
            return bytes(out)

    def _advance(self, now: float) -> None:
        # The watchdog guards the outputs: armed, or disarmed with an output still on (a mismatched HELLO).
        live = self.armed or self.current_ma.any()
        if live and self._last_rx is not None and now - self._last_rx > self.watchdog:
            trip = self._last_rx + self.watchdog
            self._heat(trip)
            self.armed, self.tripped = False, True
            self._output(np.zeros(self.channels, int), trip, "watchdog")
            self.events.append({"t": trip, "event": "watchdog", "last_frame": self._last_rx})
        self._heat(now)

    def _heat(self, t: float) -> None:
        if t > self._t:
            self.activation = thermal_step(self.activation, self.current_ma / self.max_ma, t - self._t, self.sma)
            self._t = t

    def _output(self, ma: np.ndarray, t: float, source: str) -> None:
        self.current_ma = ma
        self.history.append((t, source, tuple(int(x) for x in ma)))

    @property
    def max_request(self) -> int:
        """The longest payload a host frame can have: a SET of every channel."""
        return 3 * self.channels

    def _next_frame(self) -> bytes | None:
        """The next candidate frame in the received bytes (None until one is complete).

        A header whose LEN exceeds any request is not a frame start: the scan resumes after its SOF, so
        that one corrupted LEN byte cannot swallow the frames behind it."""
        while True:
            start = self._rx.find(p.SOF)
            if start < 0:
                del self._rx[:-1]  # the last byte may be the first half of a SOF
                return None
            del self._rx[:start]
            if len(self._rx) < p.HEADER:
                return None
            if self._rx[4] > self.max_request:
                self.events.append({"t": self._t, "event": "bad_length", "hex": bytes(self._rx[:p.HEADER]).hex()})
                del self._rx[:2]
                continue
            n = p.HEADER + self._rx[4] + 2
            if len(self._rx) < n:
                return None
            raw = bytes(self._rx[:n])
            del self._rx[:n]
            return raw

    def _answer(self, raw: bytes, now: float) -> bytes:
        try:
            f = p.decode(raw)
        except p.FrameError:
            self.events.append({"t": now, "event": "bad_crc", "hex": raw.hex()})
            # Not a frame after all: its bytes after the SOF may hold the start of the next one.
            self._rx[:0] = raw[2:]
            return p.encode(raw[2], p.Type.NAK, p.pack_nak(p.Error.BAD_CRC))
        self._last_rx = now
        if f.type == p.Type.HELLO:
            if len(f.payload) < 2:
                return self._nak(f, p.Error.BAD_LENGTH)
            self.armed = f.payload[0] == self.version[0]
            self.tripped = False
            if not self.armed and self.current_ma.any():  # a host of another version: nothing stays on for it
                self._output(np.zeros(self.channels, int), now, "disarmed")
            return p.encode(f.seq, p.Type.INFO, p.pack_info(self.version, self.channels, self.max_ma,
                                                            round(self.watchdog * 1000)))
        if f.type == p.Type.SET:
            return self._set(f, now)
        if f.type == p.Type.STOP_ALL:
            self._output(np.zeros(self.channels, int), now, "stop_all")
        elif f.type not in (p.Type.STATE, p.Type.HEARTBEAT):
            return self._nak(f, p.Error.BAD_TYPE)
        return self._ack(f, now)

    def _set(self, f: p.Frame, now: float) -> bytes:
        if not self.armed:
            return self._nak(f, p.Error.DISARMED)
        try:
            req = p.unpack_set(f.payload)
        except ValueError:
            return self._nak(f, p.Error.BAD_LENGTH)
        ma = self.current_ma.copy()
        for c, v in req.items():
            if c >= self.channels:
                return self._nak(f, p.Error.BAD_CHANNEL, c)
            if v > self.max_ma:
                return self._nak(f, p.Error.OVER_LIMIT, c)
            ma[c] = v
        self._output(ma, now, "set")
        return self._ack(f, now)

    def _ack(self, f: p.Frame, now: float) -> bytes:
        flags = (p.ARMED if self.armed else 0) | (p.TRIPPED if self.tripped else 0)
        payload = p.pack_ack(flags, round((now - self._boot) * 1000), self.current_ma, self.activation)
        return p.encode(f.seq, p.Type.ACK, payload)

    def _nak(self, f: p.Frame, code: p.Error, detail: int = 0) -> bytes:
        self.events.append({"t": self._t, "event": "nak", "error": code.name, "detail": detail})
        return p.encode(f.seq, p.Type.NAK, p.pack_nak(code, detail))

    def _hit(self, kinds) -> _Fault | None:
        """The fault of one of `kinds` due now, counted (and removed when spent)."""
        hit = next((f for f in self._faults if f.after == 0 and f.kind in kinds), None)
        if hit is not None:
            hit.count -= 1
            if hit.count <= 0:
                self._faults.remove(hit)
            self.events.append({"t": self._t, "event": "fault", "kind": hit.kind})
        return hit

    def _corrupt(self, data: bytes) -> bytes:
        hit = self._hit(_REQUEST_FAULTS) if len(data) >= p.HEADER + 2 else None
        if hit is None:
            return data
        flipped = bytearray(data)
        if hit.kind == "corrupt_request":
            flipped[-1] ^= 0x01
        else:
            flipped[4] ^= 0x80
        return bytes(flipped)

    def _fault(self, reply: bytes) -> bytes:
        hit = self._hit(_REPLY_FAULTS)
        for f in self._faults:
            if f.after > 0:
                f.after -= 1
        if hit is None:
            return reply
        if hit.kind in ("drop", "silent"):
            return b""
        if hit.kind == "corrupt":
            flipped = bytearray(reply)
            flipped[p.HEADER] ^= 0x01
            return bytes(flipped)
        return p.encode(reply[2], p.Type.INFO, p.pack_info(self.version, self.channels, self.max_ma, 0))


class SimPort:
    """A board behind pyserial's `Serial` API, in process: replies arrive inside `write`."""

    def __init__(self, board: SimulatedBoard, timeout: float = 0.1, port: str = "sim"):
        self.board, self.timeout, self.port = board, timeout, port
        self.is_open = True
        self._rx = bytearray()

    @property
    def in_waiting(self) -> int:
        return len(self._rx)

    def write(self, data: bytes) -> int:
        if not self.is_open:
            raise p.PortError(f"port {self.port!r} is closed")
        self._rx += self.board.receive(bytes(data), self.board.clock.now())
        return len(data)

    def read(self, size: int = 1) -> bytes:
        if not self.is_open:
            raise p.PortError(f"port {self.port!r} is closed")
        if len(self._rx) < size and self.timeout:
            self.board.clock.sleep(self.timeout)
        out = bytes(self._rx[:size])
        del self._rx[:size]
        return out

    def reset_input_buffer(self) -> None:
        self._rx.clear()

    def flush(self) -> None:
        """Nothing is buffered on the way out: the board has answered by the time `write` returns."""

    def close(self) -> None:
        self.is_open = False


@contextlib.contextmanager
def serve_pty(board: SimulatedBoard, poll: float = 0.005, unplug: threading.Event | None = None):
    """Serve `board` on a pseudo-terminal in a thread; yields the device path for `serial.Serial`.

    The board reads a wall clock (its own, if it has one), and its watchdog runs every `poll` seconds.
    unplug: when set, the board's side of the terminal closes, which hangs the host's side up as a pulled
    USB-serial adapter does (its writes fail with EIO, pyserial's flush with termios.error).
    """
    if not isinstance(board.clock, WallClock):
        raise ValueError("a board served on a pty runs in real time: give it a WallClock")
    master, slave = os.openpty()
    tty.setraw(slave)
    stop, closed = threading.Event(), threading.Event()

    def serve():
        while not stop.is_set():
            if unplug is not None and unplug.is_set():
                os.close(master)
                closed.set()
                return
            ready, _, _ = select.select([master], [], [], poll)
            now = board.clock.now()
            if ready:
                reply = board.receive(os.read(master, 4096), now)
                if reply:
                    os.write(master, reply)
            else:
                board.update(now)

    thread = threading.Thread(target=serve, name="puzzlebot-sim-board", daemon=True)
    thread.start()
    try:
        yield os.ttyname(slave)
    finally:
        stop.set()
        thread.join()
        if not closed.is_set():
            os.close(master)
        os.close(slave)
