"""The session log: every frame and event of a hardware session as JSON lines, and its replay as time series.

One standard JSON object per line (a non-finite number, such as a refused NaN
or inf action, is written as the string "nan", "inf" or "-inf"), appended as
it happens. What survives a session cut short:

- a crash or kill of the process: every line written so far (each is flushed
  to the operating system as it is written); a pulled serial cable is a
  `PortError`, logged as an `error` event and then `stop_all`, like any other;
- a power loss or an operating-system crash: every line up to the last
  `error` or `stop_all` event (those are fsynced to disk); later lines may be
  lost, and a line may be cut off mid-write.

A cut-off last line is left out by `read_log`, and the next session appended
to the file starts on a new line, so it and the earlier sessions stay readable.
Every line has

    t      the bridge's clock, s (simulated seconds on the simulated board)
    wall   Unix time, s
    dir    "tx" (host to board), "rx" (board to host) or "event"

frames add `seq`, `type`, `fields` (the decoded payload) and `hex` (the raw
bytes); events add `event` ("open", "connected", "play", "limit", "retry",
"error", "stop_all", "close", ...) and their own fields.

`replay` turns a log into per-channel series: what the host commanded and what
the board read back (current and activation at every ACK, with the command in
force at that moment). For the
calibration engine (`models.calibration`) the hardware run is measured data in
two ways: `Replay.drive_effects()` gives the gait-level effects the hardware
actually applied (current, period, cycles: keys of `sim_env.gait.params_from`),
to be passed with the fitted effects so the slip model (`sim_env.gait.slip_series`)
is driven as the modules were; and `Replay.observations()` gives the board's
read-back currents as `Observations` (site = channel, condition = time), to
compare with `Replay.expected` (the commanded currents) as a model of the driver
itself.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SYNCED = ("error", "stop_all")
"""Events fsynced to disk as they are written (rare, and what a post-mortem needs first)."""


class SessionLog:
    """Append-only JSON-lines writer; `clock` gives each line's `t`."""

    def __init__(self, path: str | Path, clock):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.clock = clock
        self._fh = open(self.path, "a")
        if _cut_off(self.path):
            self._fh.write("\n")  # end the line a crash cut off: this session must not be glued onto it

    def write(self, direction: str, **fields) -> dict:
        entry = {"t": self.clock.now(), "wall": time.time(), "dir": direction, **fields}
        if not self._fh.closed:
            try:
                line = json.dumps(entry, allow_nan=False, default=_plain)
            except ValueError:  # a NaN or inf, e.g. a refused action: rare, so only then is the entry walked
                line = json.dumps(_finite(entry), allow_nan=False)
            self._fh.write(line + "\n")
            self._fh.flush()
            if fields.get("event") in SYNCED:
                os.fsync(self._fh.fileno())
        return entry

    def event(self, name: str, **fields) -> dict:
        return self.write("event", event=name, **fields)

    def close(self) -> None:
        self._fh.close()


def _plain(obj):
    """numpy scalars and arrays as Python numbers and lists."""
    if isinstance(obj, (np.generic, np.ndarray)):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _finite(obj):
    """`obj` with every non-finite float as its name, "nan", "inf" or "-inf" (float() reads them back)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.generic):
        return _finite(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def _cut_off(path: Path) -> bool:
    """True when the file at `path` does not end with a newline (a line was cut off mid-write)."""
    with open(path, "rb") as fh:
        if not fh.seek(0, os.SEEK_END):
            return False
        fh.seek(-1, os.SEEK_END)
        return fh.read(1) != b"\n"


def read_log(path: str | Path) -> list[dict]:
    """The entries of a session log. A line cut off mid-write is left out: the file's last line, or the
    last of a session (the next line opens another); any other line that is not JSON raises ValueError
    naming the file and line."""
    lines = Path(path).read_text().split("\n")
    out, cut = [], None
    for i, line in enumerate(lines, 1):
        if not line:
            continue
        try:
            entry = json.loads(line)
        except json.JSONDecodeError as exc:
            if cut:
                raise cut
            cut = ValueError(f"{path}:{i} is not a JSON line: {exc}")
            continue
        if cut and not (isinstance(entry, dict) and entry.get("event") == "open"):
            raise cut
        out.append(entry)
        cut = None
    return out


@dataclass(frozen=True, eq=False)
class Replay:
    """Per-channel series of one session (currents in A, times on the bridge's clock in s)."""

    t: np.ndarray
    """(n,) time of each state read back (every ACK)."""
    current: np.ndarray
    """(n, channels) currents the board reported."""
    activation: np.ndarray
    """(n, channels) the coils' activation the board reported (0 cold, 1 hot)."""
    expected: np.ndarray
    """(n, channels) the currents the host had commanded when each state was read back."""
    command_t: np.ndarray
    """(m,) time of each SET or STOP_ALL sent."""
    command: np.ndarray
    """(m, channels) currents commanded by each SET (after the host's limits) or STOP_ALL (all 0), A."""
    events: tuple[dict, ...]
    """The log's events (limits, retries, errors, stop-all), in order."""

    def at(self, times) -> np.ndarray:
        """(len(times), channels) board-reported currents held from each read-back to the next (0 before the first)."""
        idx = np.searchsorted(self.t, np.asarray(times, float), side="right") - 1
        out = np.where(idx[:, None] >= 0, self.current[np.maximum(idx, 0)], 0.0)
        return out

    def drive_effects(self) -> dict:
        """The gait-level drive the hardware applied: median 'on' current (A), median period between a
        channel's switch-ons (s), and cycles (switch-ons of the busiest channel)."""
        on = self.command > 0
        was = np.vstack([np.zeros((1, on.shape[1]), bool), on[:-1]])
        rises = [self.command_t[on[:, c] & ~was[:, c]] for c in range(on.shape[1])]
        gaps = np.concatenate([np.diff(r) for r in rises] + [np.array([])])
        return {"current": float(np.median(self.command[on])) if on.any() else 0.0,
                "period": float(np.median(gaps)) if len(gaps) else None,
                "cycles": max((len(r) for r in rises), default=0)}

    def observations(self, sigma: float = 1e-3):
        """The read-back currents as `models.calibration.Observations` (A; sigma: one sigma, A)."""
        from models.calibration import Observations

        n, ch = self.current.shape
        return Observations(values=self.current.ravel(), sigma=np.full(n * ch, sigma),
                            site=np.tile([f"ch{c}" for c in range(ch)], n),
                            condition=np.repeat([f"{t:.6f}s" for t in self.t], ch),
                            component=np.full(n * ch, "current_a"))


def sessions(entries: list[dict]) -> list[list[dict]]:
    """The entries of a log split into sessions (each starts with an 'open' event; logs are appended)."""
    out: list[list[dict]] = []
    for e in entries:
        if e.get("event") == "open" or not out:
            out.append([])
        out[-1].append(e)
    return out


def replay(path: str | Path, channels: int | None = None, session: int = -1) -> Replay:
    """Read one session of a log (default the last) into a Replay; `channels` defaults to the board's
    (from its INFO) or the widest SET."""
    split = sessions(read_log(path))
    if not split:
        raise ValueError(f"{path} holds no log entries")
    entries = split[session]
    def is_ack(e):
        return e.get("dir") == "rx" and e.get("type") == "ACK" and "current_ma" in e["fields"]

    def is_command(e):
        return e.get("dir") == "tx" and e.get("type") in ("SET", "STOP_ALL")

    acks = [e for e in entries if is_ack(e)]
    if channels is None:
        info = [e["fields"]["channels"] for e in entries if e.get("type") == "INFO" and "channels" in e["fields"]]
        widest = [int(c) + 1 for e in entries if is_command(e) for c in e["fields"].get("current_ma", {})]
        channels = info[0] if info else max(widest + [len(a["fields"]["current_ma"]) for a in acks] + [0])
    state = np.zeros(channels)
    command_t, command, expected = [], [], []
    for e in entries:  # in log order: at equal times (virtual clock) the order says what came first
        if is_command(e):
            state = np.zeros(channels) if e["type"] == "STOP_ALL" else state.copy()
            for c, ma in e["fields"].get("current_ma", {}).items():
                state[int(c)] = ma / 1000
            command_t.append(e["t"])
            command.append(state)
        elif is_ack(e):
            expected.append(state)
    cur = np.array([a["fields"]["current_ma"][:channels] for a in acks], float).reshape(-1, channels) / 1000
    act = np.array([a["fields"]["activation"][:channels] for a in acks], float).reshape(-1, channels)
    return Replay(t=np.array([a["t"] for a in acks], float), current=cur, activation=act,
                  expected=np.array(expected).reshape(-1, channels), command_t=np.array(command_t, float),
                  command=np.array(command).reshape(-1, channels),
                  events=tuple(e for e in entries if e.get("dir") == "event"))
