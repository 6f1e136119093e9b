"""The host side of the SMA hardware bridge: gaits and env-style actions on a driver board, within limits.

A `Bridge` owns a port (a pyserial `Serial`, the in-process `SimPort`, or none
for a dry run), a `SessionLog`, a `ChannelMap` (module x limb -> board channel;
docked and passive limbs idle, as in `sim_env.gait`) and the coil `Limits`.

Limits, per SMA coil (board channel), checked on the host before anything is
sent and again while a command is held:

- current above `max_current` (at most 65.535 A, the protocol's u16 mA): **clamped** to it; currents
  are sent in whole mA, the nearest one but never above the limit;
- current negative or not finite: **refused** (ParameterError; nothing sent);
- current on an idle limb (docked, or a passive module): **clamped** to 0;
- on continuously for `max_on_time`: **forced off**;
- on for `max_duty` of the last `duty_window` seconds: **forced off**, and a
  turn-on while the window is that full is **refused** (held at 0).

A coil forced off stays off until its command goes to zero (a new switch-on
is needed), and a switch-on within `min_off_time` of the forced off is
**refused** (held at 0). Every clamp, refusal and forced off is logged (session log and
the `puzzlebot.hardware` logger). The board has its own limit too: it
refuses (NAK OVER_LIMIT) a current above its hardware maximum.

Heartbeat: any frame feeds the board's watchdog, and `hold` (the wait between
commands) sends HEARTBEAT whenever nothing was sent for `heartbeat` seconds
(default a quarter of the board's watchdog timeout). There is deliberately no
background heartbeat thread: the heartbeat comes from the control loop
itself, so a host whose loop hangs (a deadlocked controller, a stopped
debugger) stops feeding the watchdog and the board switches off within its
timeout. Every exit path sends STOP_ALL: the end of `play`, an exception or
KeyboardInterrupt inside it, and the context manager's `__exit__`.
"""

from __future__ import annotations

import contextlib
import logging
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from models.errors import ParameterError, check_range
from models.sma import SMAParams
from sim_env.gait import ROTATION, state_limbs
from sim_env.hardware import protocol as p
from sim_env.hardware.board import SimPort, SimulatedBoard
from sim_env.hardware.clock import VirtualClock, WallClock
from sim_env.hardware.log import SessionLog

log = logging.getLogger("puzzlebot.hardware")

try:
    import termios
    _PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, termios.error)
except ImportError:  # not POSIX
    _PORT_ERRORS = (OSError,)
"""What a port raises when its device is gone: OSError (pyserial's SerialException is one), and termios.error,
which is not, from pyserial's flush of a hung-up tty (a pulled USB-serial adapter)."""

_REPLY_FIELDS = {p.Type.INFO: {"version", "channels", "max_current_ma", "watchdog_ms"},
                 p.Type.ACK: {"armed", "tripped", "current_ma"}, p.Type.NAK: {"error", "detail"}}
"""The fields the host reads of each reply: a reply without them is malformed (a FrameError, retried)."""

SIM_PORTS = ("sim", "loop://")
"""Port URLs served by the in-process simulated board."""
GAITS = {"rotation": ROTATION}
TIME_TOL = 1e-9
"""Seconds: two times closer than this are the same instant (deadlines computed in float64)."""
MA_TOL = 1e-6
"""mA: float64 noise of a limit in A turned into mA (1.001 * 1000 = 1000.9999999999999 is 1001 mA)."""


@lru_cache(maxsize=1)
def pair_docked() -> tuple[int, int]:
    """The docked limb slot of each module of the gait scene's pair (`sim_env.scene.build_pair`)."""
    from sim_env.scene import SceneParams, topology

    _, nb_slot = topology(SceneParams().topology).modules[0].neighbours[0]
    return 0, nb_slot


@dataclass(frozen=True)
class ChannelMap:
    """Which board channel drives each module's limb; which limbs idle."""

    modules: int = 2
    limbs: int = 4
    docked: tuple[int | None, ...] | None = None
    """Docked limb slot of each module (idle), or None; default: the gait scene's pair for 2 modules, else none."""
    passive: tuple[int, ...] = ()
    """Modules that do not run the gait (all limbs idle): (1,) is the 'single' scenario."""
    channels: tuple[int, ...] | None = None
    """Board channel of limb k of module m at index m * limbs + k; default that index."""

    def __post_init__(self):
        if self.modules < 1 or self.limbs < 1:
            raise ParameterError("modules x limbs", (self.modules, self.limbs), "at least 1 x 1")
        if self.docked is None:
            object.__setattr__(self, "docked", pair_docked() if self.modules == 2 else (None,) * self.modules)
        if len(self.docked) != self.modules or any(d is not None and not 0 <= d < self.limbs for d in self.docked):
            raise ParameterError("docked", self.docked, f"{self.modules} limb slots in [0, {self.limbs}) or None")
        if any(not 0 <= m < self.modules for m in self.passive):
            raise ParameterError("passive", self.passive, f"module indices in [0, {self.modules})")
        if self.channels is None:
            object.__setattr__(self, "channels", tuple(range(self.size)))
        if len(self.channels) != self.size or len(set(self.channels)) != self.size or min(self.channels) < 0:
            raise ParameterError("channels", self.channels, f"{self.size} distinct board channels >= 0")

    @property
    def size(self) -> int:
        """Limbs in all: the length of an env-style action."""
        return self.modules * self.limbs

    @property
    def board_channels(self) -> int:
        """Channels the board needs: the highest mapped channel + 1."""
        return max(self.channels) + 1

    @property
    def idle(self) -> np.ndarray:
        """(size,) bool: limbs held at 0 whatever the command (docked, or on a passive module)."""
        out = np.zeros((self.modules, self.limbs), bool)
        for m, d in enumerate(self.docked):
            out[m] = m in self.passive
            if d is not None:
                out[m, d] = True
        return out.ravel()

    def gait_currents(self, state: int, current: float) -> np.ndarray:
        """(size,) limb currents of gait `state` (`sim_env.gait` semantics), A."""
        on = np.concatenate([state_limbs(state, self.limbs, d) for d in self.docked]) & ~self.idle
        return np.where(on, current, 0.0)

    def to_board(self, limb_currents: np.ndarray) -> np.ndarray:
        """(board_channels,) currents per board channel from (size,) limb currents."""
        out = np.zeros(self.board_channels)
        out[list(self.channels)] = limb_currents
        return out

    def from_board(self, channel_currents: np.ndarray) -> np.ndarray:
        return np.asarray(channel_currents)[list(self.channels)]


@dataclass(frozen=True)
class Limits:
    """Safety limits of each SMA coil, enforced on the host (see the module docstring for clamp or refuse)."""

    max_current: float | tuple[float, ...] = SMAParams().max_current
    """A: one for every channel, or one per board channel; at most 65.535 A, what the protocol's u16 mA carries."""
    max_on_time: float = 2.0
    """Longest continuous on-time, s (tau_heat = 0.6 s: the coil is fully hot after about 2 s)."""
    min_off_time: float = SMAParams().tau_cool
    """After a forced off, how long a coil stays off before it may be switched on again, s (tau_cool = 2.5 s;
    it must also be commanded 0 first). Without it a controller that answers a forced off with 0 and then on
    again would keep a coil on for twice `max_on_time`, with no gap."""
    max_duty: float = 0.5
    """Largest fraction of `duty_window` a coil may be on (the rotation gait uses 0.25)."""
    duty_window: float = 8.0
    """Sliding window of the duty cycle, s (about 3 tau_cool: the coil's mean temperature follows it)."""

    def __post_init__(self):
        for m in np.atleast_1d(self.max_current):
            check_range("max_current", float(m), 0.0, p.MAX_MA / 1000)
        check_range("max_on_time", self.max_on_time, 0.0, np.inf, lo_open=True)
        check_range("min_off_time", self.min_off_time, 0.0, np.inf, hi_open=True)
        check_range("max_duty", self.max_duty, 0.0, 1.0, lo_open=True)
        check_range("duty_window", self.duty_window, 0.0, np.inf, lo_open=True, hi_open=True)


class Guard:
    """The limits' bookkeeping per channel: on-intervals, latches; pure in time (`now` is passed in)."""

    def __init__(self, limits: Limits, channels: int, board_max: float = math.inf):
        cap = np.atleast_1d(np.asarray(limits.max_current, float))
        if len(cap) not in (1, channels):
            raise ParameterError("max_current", limits.max_current, f"one value or {channels} (one per channel)")
        self.limits, self.max = limits, np.minimum(np.broadcast_to(cap, (channels,)), board_max)
        self.max_ma = np.floor(self.max * 1000 + MA_TOL).astype(int)  # whole mA, rounded down: the most a SET sends
        self.applied = np.zeros(channels)
        self.on_since = np.full(channels, np.nan)
        self.latched = np.zeros(channels, bool)
        self.forced_off_at = np.full(channels, -np.inf)
        self._intervals: list[list[tuple[float, float]]] = [[] for _ in range(channels)]

    def on_in_window(self, c: int, now: float) -> float:
        """Seconds channel c was on during the last duty window."""
        lo = now - self.limits.duty_window
        self._intervals[c] = [iv for iv in self._intervals[c] if iv[1] > lo]
        total = sum(b - max(a, lo) for a, b in self._intervals[c])
        return total + (now - max(self.on_since[c], lo) if self.applied[c] > 0 else 0.0)

    @property
    def _duty_budget(self) -> float:
        """On-seconds allowed per window (inf: a duty of 1 is no limit)."""
        return self.limits.max_duty * self.limits.duty_window if self.limits.max_duty < 1 else math.inf

    def _duty_full(self, c: int, now: float) -> bool:
        return self.on_in_window(c, now) >= self._duty_budget - TIME_TOL

    def request(self, now: float, requested: np.ndarray) -> tuple[np.ndarray, list[dict]]:
        """The currents to apply for `requested` (finite, >= 0) at `now`, and the limit events."""
        events = self.expire(now)
        applied = np.array(requested, float)
        for c in range(len(applied)):
            if applied[c] > self.max[c]:
                events.append({"limit": "max_current", "action": "clamped", "channel": c,
                               "requested": float(applied[c]), "applied": float(self.max[c])})
                applied[c] = self.max[c]
            cooling = now - self.forced_off_at[c] < self.limits.min_off_time - TIME_TOL
            if applied[c] == 0:
                self.latched[c] = False
            elif self.latched[c]:
                events.append({"limit": "latched", "action": "refused", "channel": c,
                               "requested": float(applied[c]), "why": "forced off until commanded 0"})
                applied[c] = 0.0
            elif self.applied[c] == 0 and self._duty_full(c, now):
                events.append({"limit": "max_duty", "action": "refused", "channel": c,
                               "requested": float(applied[c]), "on_in_window": self.on_in_window(c, now)})
                applied[c] = 0.0
            elif self.applied[c] == 0 and cooling:
                events.append({"limit": "min_off_time", "action": "refused", "channel": c,
                               "requested": float(applied[c]), "off_for": now - self.forced_off_at[c]})
                applied[c] = 0.0
        self._switch(now, applied)
        return applied, events

    def deadline(self, now: float) -> float:
        """The next time a limit forces a coil off if nothing changes (inf when none is on)."""
        t = math.inf
        for c in np.flatnonzero(self.applied > 0):
            # The window's on-time grows at most one second per second: this is never late.
            t = min(t, self.on_since[c] + self.limits.max_on_time, now + self._duty_budget - self.on_in_window(c, now))
        return t

    def expire(self, now: float) -> list[dict]:
        """Force off the coils whose on-time or duty cycle reached its limit at `now`; their events."""
        events, applied = [], self.applied.copy()
        for c in np.flatnonzero(self.applied > 0):
            on_for = now - self.on_since[c]
            if on_for >= self.limits.max_on_time - TIME_TOL:
                events.append({"limit": "max_on_time", "action": "forced_off", "channel": int(c), "on_for": on_for})
            elif self._duty_full(c, now):
                events.append({"limit": "max_duty", "action": "forced_off", "channel": int(c),
                               "on_in_window": self.on_in_window(c, now)})
            else:
                continue
            applied[c] = 0.0
            self.latched[c] = True
            self.forced_off_at[c] = now
        self._switch(now, applied)
        return events

    def off(self, now: float) -> None:
        self._switch(now, np.zeros_like(self.applied))

    def _switch(self, now: float, applied: np.ndarray) -> None:
        for c in range(len(applied)):
            if applied[c] > 0 and self.applied[c] == 0:
                self.on_since[c] = now
            elif applied[c] == 0 and self.applied[c] > 0:
                self._intervals[c].append((self.on_since[c], now))
                self.on_since[c] = np.nan
        self.applied = applied


def open_port(url: str, clock, timeout: float = 0.1, baud: int = 115200, board: SimulatedBoard | None = None):
    """A port for `url`: 'sim' or 'loop://' is the simulated board (on `clock`), anything else a pyserial URL."""
    if url in SIM_PORTS:
        return SimPort(board or SimulatedBoard(clock=clock), timeout=timeout, port=url)
    try:
        import serial
    except ImportError:
        raise p.PortError(f"port {url!r} needs pyserial, which is not installed: pip install puzzlebot[hardware]") \
            from None
    try:
        return serial.serial_for_url(url, baudrate=baud, timeout=timeout)
    except (serial.SerialException, ValueError, OSError) as exc:
        raise p.PortError(f"cannot open port {url!r}: {exc}") from None


class Bridge:
    """A session with one driver board: connect, command within the limits, heartbeat, log, stop.

    Use `Bridge.open(url, log_path)` as a context manager; `play` runs a gait, `apply` + `hold` run
    env-style actions (a current per limb, A) from a controller.
    """

    def __init__(self, port, log_: SessionLog, clock, channel_map: ChannelMap | None = None,
                 limits: Limits = Limits(), retries: int = 2, heartbeat: float | None = None):
        self.port, self.log, self.clock = port, log_, clock
        self.map, self.limits, self.retries = channel_map or ChannelMap(), limits, retries
        self.name = getattr(port, "port", None) or "dry-run"
        self._heartbeat = heartbeat
        self.heartbeat_interval = math.inf
        self.info: dict = {}
        self.guard = Guard(limits, self.map.board_channels)
        self.counts = {"frames_sent": 0, "replies": 0, "retries": 0, "clamped": 0, "refused": 0, "forced_off": 0}
        self.final_all_off: bool | None = None
        self.error: str | None = None
        self._seq, self._last_tx, self._t0 = 0, clock.now(), clock.now()
        self._ma = np.zeros(self.map.board_channels, int)
        self._stopped, self._closed = False, False
        self._warned: set[tuple[str, str]] = set()

    @property
    def dry_run(self) -> bool:
        return self.port is None

    @classmethod
    def open(cls, url: str | None, log_path: str | Path, *, clock=None, channel_map: ChannelMap | None = None,
             limits: Limits = Limits(), retries: int = 2, timeout: float = 0.1, baud: int = 115200,
             heartbeat: float | None = None, board: SimulatedBoard | None = None) -> Bridge:
        """Open `url` (None: a dry run, no port), say HELLO and check the board; the log is opened first.

        clock: default wall time on a real port, else the given simulated board's clock or virtual time.
        """
        real = url is not None and url not in SIM_PORTS
        clock = clock or (WallClock() if real else board.clock if board is not None else VirtualClock())
        if real and not (isinstance(clock, WallClock) and clock.scale == 1):
            raise ParameterError("time scale", getattr(clock, "scale", math.inf), "1 on a real port")
        session = SessionLog(log_path, clock)
        session.event("open", port=url, dry_run=url is None)
        try:
            port = None if url is None else open_port(url, clock, timeout, baud, board)
        except p.PortError as exc:
            session.event("error", error=type(exc).__name__, message=str(exc))
            session.close()
            raise
        bridge = cls(port, session, clock, channel_map, limits, retries, heartbeat)
        try:
            bridge.connect()
        except BaseException as exc:
            bridge._record(exc)
            bridge.close()
            raise
        return bridge

    def __enter__(self) -> Bridge:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc is not None:
            self._record(exc)
        self.close()
        return False

    def connect(self) -> dict:
        """HELLO: check the board's protocol version and channels; take its watchdog timeout and maximum;
        then STOP_ALL, so the session starts with every output off."""
        if self.dry_run:
            self.info = {"dry_run": True, "channels": self.map.board_channels}
            self.log.event("connected", **self.info)
            return self.info
        info = self._transact(p.Type.HELLO, p.pack_version(p.VERSION), expect=p.Type.INFO)
        if info["version"][0] != p.VERSION[0]:
            raise p.VersionMismatch(f"board on {self.name!r} speaks protocol {info['version'][0]}.{info['version'][1]}"
                                    f", this host {p.VERSION[0]}.{p.VERSION[1]}: major versions differ, refused")
        if info["channels"] < self.map.board_channels:
            raise p.BoardFault(f"board on {self.name!r} has {info['channels']} channels; the channel map needs "
                               f"{self.map.board_channels}")
        watchdog = info["watchdog_ms"] / 1000
        self.heartbeat_interval = watchdog / 4 if self._heartbeat is None else self._heartbeat
        if not 0 < self.heartbeat_interval <= watchdog / 2:
            raise ParameterError("heartbeat", self.heartbeat_interval, f"(0, {watchdog / 2}] s: half the board's "
                                                                      f"watchdog timeout {watchdog} s")
        self.guard = Guard(self.limits, self.map.board_channels, info["max_current_ma"] / 1000)
        self.info = info
        self.log.event("connected", **info, heartbeat_s=self.heartbeat_interval)
        self._check(self._transact(p.Type.STOP_ALL))  # start from every output off, whatever came before
        return info

    # Commands.

    def apply(self, action) -> np.ndarray:
        """Env-style action: the current of every limb, A, (modules * limbs,) module-major or (modules, limbs).

        Returns the limb currents applied after the limits (idle limbs 0, over-limit clamped, forced-off 0).
        """
        a = np.asarray(action, float)
        if a.shape not in ((self.map.size,), (self.map.modules, self.map.limbs)):
            raise ParameterError("action shape", a.shape, f"({self.map.size},) or ({self.map.modules}, "
                                                          f"{self.map.limbs}): one current per limb, A")
        a = a.ravel()
        bad = np.flatnonzero(~np.isfinite(a) | (a < 0))
        if len(bad):
            i = int(bad[0])
            self._limit({"limit": "range", "action": "refused", "limb": i, "requested": float(a[i])})
            raise ParameterError(f"action[{i}]", float(a[i]), "[0, inf) A, finite (above the limit: clamped)")
        for i in np.flatnonzero(self.map.idle & (a > 0)):
            self._limit({"limit": "idle_limb", "action": "clamped", "limb": int(i), "requested": float(a[i]),
                         "applied": 0.0})
        a = np.where(self.map.idle, 0.0, a)
        applied, events = self.guard.request(self.clock.now(), self.map.to_board(a))
        for e in events:
            self._limit(e)
        self._send()
        return self.map.from_board(applied)

    def hold(self, seconds: float) -> None:
        """Keep the present command for `seconds`: heartbeat, and force coils off at their limits on time."""
        check_range("seconds", seconds, 0.0, np.inf, hi_open=True)
        end = self.clock.now() + seconds
        while (now := self.clock.now()) < end - TIME_TOL:
            wake = min(end, self._last_tx + self.heartbeat_interval, self.guard.deadline(now))
            self.clock.sleep(wake - now)
            self._keep_alive()

    def heartbeat(self) -> None:
        """Feed the board's watchdog; fail if the board's outputs are not what the host commanded."""
        self._check(self._transact(p.Type.HEARTBEAT))

    def play(self, gait=ROTATION, period: float = 4.0, cycles: int = 1, current: float = 0.5) -> dict:
        """Run `cycles` cycles of `gait` (states: bitmasks over limb slots), each state held period / len(gait) s,
        'on' limbs at `current` A; stop-all at the end and on every way out. Returns `summary()`."""
        if not gait or any(not 0 <= s < 2**self.map.limbs for s in gait):
            raise ParameterError("gait", tuple(gait), f"a non-empty sequence of states in [0, {2**self.map.limbs})")
        check_range("period", period, 0.0, np.inf, lo_open=True, hi_open=True)
        check_range("current", current, 0.0, np.inf, hi_open=True)
        if cycles < 0:
            raise ParameterError("cycles", cycles, "[0, inf)")
        self.log.event("play", gait=[int(s) for s in gait], period=period, cycles=cycles, current=current,
                       docked=list(self.map.docked), passive=list(self.map.passive))
        hold = period / len(gait)
        try:
            for _ in range(cycles):
                for state in gait:
                    self.apply(self.map.gait_currents(state, current))
                    self.hold(hold)
        except BaseException as exc:
            self._record(exc)
            raise
        finally:
            self.stop_all("end of play")
        return self.summary()

    def stop_all(self, reason: str = "") -> bool:
        """Every output off. Never raises a link error (the board's watchdog is the fallback);
        True when the board confirmed all off (or on a dry run)."""
        self.guard.off(self.clock.now())
        self._ma[:] = 0
        error = None
        try:
            if not self.dry_run:
                self._flush("STOP_ALL")  # a reply to an interrupted command must not pass for ours
            state = self._transact(p.Type.STOP_ALL)
            ok = state is None or not any(state["current_ma"])
        except Exception as exc:  # whatever the link does; KeyboardInterrupt and SystemExit still pass
            ok, error = False, f"{type(exc).__name__}: {exc}"
        self.log.event("stop_all", confirmed=ok, reason=reason, **({"error": error} if error else {}))
        (log.info if ok else log.error)("stop-all on %s %s%s", self.name, "confirmed" if ok else "NOT confirmed",
                                        f": {error}" if error else "")
        self.final_all_off, self._stopped = ok, True
        return ok

    def close(self) -> None:
        """Stop-all (unless just done), then close the port and the log. Idempotent."""
        if self._closed:
            return
        self._closed = True
        # Whatever stop-all does, the close event, the port and the log follow it (callbacks run last first).
        with contextlib.ExitStack() as after:
            after.callback(self.log.close)
            after.callback(self._close_port)
            after.callback(lambda: self.log.event("close", **self.summary()))
            if not self._stopped:
                self.stop_all("close")

    def _close_port(self) -> None:
        try:
            if self.port is not None:
                self.port.close()
        except _PORT_ERRORS as exc:
            log.warning("closing %s: %s", self.name, exc)

    def summary(self) -> dict:
        return {"port": self.name, "dry_run": self.dry_run, **self.counts, "final_all_off": self.final_all_off,
                "error": self.error, "sim_seconds": self.clock.now() - self._t0}

    # The link.

    def _send(self) -> None:
        # The nearest mA, but never above the limit: 0.9996 A against a 0.9996 A limit is 999 mA, not 1000.
        self._ma = np.minimum(np.round(self.guard.applied * 1000), self.guard.max_ma).astype(int)
        self._stopped = False
        self._check(self._transact(p.Type.SET, p.pack_set({c: int(self._ma[c]) for c in self.map.channels})))

    def _keep_alive(self) -> None:
        events = self.guard.expire(self.clock.now())
        for e in events:
            self._limit(e)
        if events:
            self._send()
        elif self.clock.now() >= self._last_tx + self.heartbeat_interval - TIME_TOL:
            self.heartbeat()

    def _check(self, state: dict | None) -> None:
        if state is None:
            return
        if state["tripped"] or not state["armed"]:
            raise p.BoardFault(f"board on {self.name!r} is disarmed: its watchdog tripped (outputs off)"
                               if state["tripped"] else f"board on {self.name!r} is disarmed")
        got = np.asarray(state["current_ma"][:len(self._ma)])
        if not np.array_equal(got, self._ma):
            raise p.BoardFault(f"board on {self.name!r} reports currents {got.tolist()} mA; "
                               f"commanded {self._ma.tolist()} mA")

    def _transact(self, type_: p.Type, payload: bytes = b"", expect: p.Type = p.Type.ACK) -> dict | None:
        """Send one frame and return the decoded reply's fields (None on a dry run); retry a lost or
        corrupted reply and a NAK BAD_CRC `retries` times (every command is idempotent)."""
        for attempt in range(self.retries + 1):
            seq, self._seq = self._seq, (self._seq + 1) % 256
            raw = p.encode(seq, type_, payload)
            frame = p.Frame(seq, int(type_), payload)
            self.log.write("tx", seq=seq, type=type_.name, fields=p.fields(frame), hex=raw.hex(),
                           **({"dry_run": True} if self.dry_run else {}))
            self.counts["frames_sent"] += 1
            self._last_tx = self.clock.now()
            if self.dry_run:
                return None
            what = f"{type_.name} seq {seq}"
            try:
                reply = self._exchange(raw, what)
            except (p.NoReply, p.FrameError) as exc:
                if attempt == self.retries:
                    raise
                self.counts["retries"] += 1
                self.log.event("retry", attempt=attempt + 1, error=type(exc).__name__, message=str(exc))
                log.warning("retrying %s on %s: %s", what, self.name, exc)
                self._flush(what)
                continue
            f = p.fields(reply)
            if reply.type == p.Type.NAK:
                raise p.BoardFault(f"board on {self.name!r} refused {what}: NAK {f['error']} (detail {f['detail']})")
            if reply.type != expect or reply.seq != seq:
                raise p.UnexpectedReply(f"unexpected reply from {self.name!r} to {what}: expected {expect.name} "
                                        f"seq {seq}, got {reply.name} seq {reply.seq}")
            return f
        raise AssertionError("unreachable: the last attempt returns or raises")

    def _exchange(self, raw: bytes, what: str) -> p.Frame:
        """Write one frame and read its reply: NoReply, FrameError (retryable), PortError (the device is gone)."""
        try:
            self.port.write(raw)
            reply = self._read(what)
        except _PORT_ERRORS as exc:  # pyserial's SerialException too: unplugged, reset
            raise p.PortError(f"port {self.name!r} failed during {what}: {exc}") from None
        if reply is None:
            raise p.NoReply(f"no reply from {self.name!r} to {what} within {self.port.timeout} s")
        if reply.type == p.Type.NAK and reply.payload[:1] == bytes([p.Error.BAD_CRC]):
            raise p.FrameError(f"board on {self.name!r} received {what} corrupted (NAK BAD_CRC)")
        return reply

    def _flush(self, what: str) -> None:
        """Drop what the port has received (stale replies); PortError when the device is gone."""
        try:
            self.port.reset_input_buffer()
        except _PORT_ERRORS as exc:
            raise p.PortError(f"port {self.name!r} failed flushing its input before {what}: {exc}") from None

    def _read(self, what: str) -> p.Frame | None:
        """The reply frame (None when nothing came), logged; FrameError when it is not a frame."""
        head = self.port.read(p.HEADER)
        if not head:
            return None
        raw = head + (self.port.read(head[4] + 2) if len(head) == p.HEADER and head[:2] == p.SOF else b"")
        self.counts["replies"] += 1
        try:
            frame = p.decode(raw)
        except p.FrameError as exc:
            self.log.write("rx", hex=raw.hex(), error=str(exc))
            raise p.FrameError(f"corrupted reply from {self.name!r} to {what}: {exc}") from None
        f = p.fields(frame)
        self.log.write("rx", seq=frame.seq, type=frame.name, fields=f, hex=raw.hex())
        if frame.type in _REPLY_FIELDS and not _REPLY_FIELDS[frame.type] <= f.keys():
            raise p.FrameError(f"malformed {frame.name} from {self.name!r} to {what} (CRC valid): payload "
                               f"{frame.payload.hex() or 'empty'}")
        return frame

    def _limit(self, event: dict) -> None:
        self.counts[event["action"]] += 1
        self.log.event("limit", **event)
        # The session log has every one; stderr gets the first of each kind (a gait repeats them every cycle).
        kind = (event["limit"], event["action"])
        level = logging.DEBUG if kind in self._warned else logging.WARNING
        self._warned.add(kind)
        log.log(level, "limit %s: %s %s%s", *kind,
                ", ".join(f"{k}={v}" for k, v in event.items() if k not in ("limit", "action")),
                "" if level == logging.DEBUG else " (further ones of this kind: session log only)")

    def _record(self, exc: BaseException) -> None:
        if self.error is None:
            self.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            self.log.event("error", error=type(exc).__name__, message=str(exc))
