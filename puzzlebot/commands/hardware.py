"""`puzzlebot hardware`: play a gait on an SMA driver board (or the simulated one), replay a session log.

    puzzlebot hardware play --port URL --gait rotation --cycles 120 [--dry-run] --log FILE
    puzzlebot hardware replay --log FILE

`--port sim` (or `loop://`) is the simulated board, in virtual time unless
`--time-scale S` asks for S simulated seconds per wall second; a real port
(`/dev/ttyUSB0`, any pyserial URL) needs pyserial and runs in real time.
`--dry-run` opens no port: it logs the frames that would be sent, with the
limits applied. Protocol and limits: docs/hardware.md.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
from pathlib import Path

HELP = "play a gait on an SMA driver board or the simulated one, within coil limits; replay a session log"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    # Defaults left None here are the model's (GaitParams, WireParams, Limits), resolved in run:
    # building the parser must not import MuJoCo.
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    play = sub.add_parser("play", help="play a gait through the bridge", description=__doc__.splitlines()[0])
    play.add_argument("--port", default=None, help="serial port or pyserial URL; 'sim' or 'loop://' for the "
                                                   "simulated board (required unless --dry-run)")
    play.add_argument("--gait", choices=("rotation",), default="rotation", help="gait (default rotation)")
    play.add_argument("--cycles", type=int, default=120, help="gait cycles (default 120)")
    play.add_argument("--period", type=float, default=None, help="seconds per gait cycle (default: the gait "
                                                                 "model's)")
    play.add_argument("--current", type=float, default=None, help="current of an 'on' limb, A, at most 65.535; "
                                                                  "above --max-current clamped (default: the gait "
                                                                  "model's)")
    play.add_argument("--modules", type=int, default=2, help="modules wired to the board, 4 limbs each, channel "
                                                             "4 m + k for limb k of module m (default 2)")
    play.add_argument("--docked", default=None,
                      help="docked (idle) limb slot per module, e.g. '0,1' or '-,-' (default: the gait scene's "
                           "pair for 2 modules, none otherwise)")
    play.add_argument("--scenario", choices=("collective", "single"), default="collective",
                      help="every module runs the gait, or module 0 only (default collective)")
    play.add_argument("--max-current", type=float, default=None,
                      help="per-coil current limit, A, at most 65.535; above it (or the board's own "
                           "maximum) commands are clamped (default: the SMA's maximum)")
    play.add_argument("--max-on-time", type=float, default=None,
                      help="longest continuous on-time of a coil, s; then forced off (default: Limits')")
    play.add_argument("--min-off-time", type=float, default=None,
                      help="how long a coil forced off stays off before a switch-on is accepted, s "
                           "(default: Limits', the SMA's cooling time constant)")
    play.add_argument("--max-duty", type=float, default=None,
                      help="largest on-fraction of a coil over the duty window; then forced off and turn-ons "
                           "refused (default: Limits')")
    play.add_argument("--time-scale", type=float, default=None,
                      help="simulated board only: simulated seconds per wall second; inf = virtual time, no "
                           "waiting (default inf on the simulated board, 1 on a real port)")
    play.add_argument("--baud", type=int, default=115200, help="baud rate of a real port (default 115200)")
    play.add_argument("--log", type=Path, default=None, help="session log, JSON lines, appended (default "
                                                             "OUT/hardware.jsonl)")
    play.add_argument("--dry-run", action="store_true", help="open no port: log the frames that would be sent")
    add_output_arguments(play, default_out="runs/hardware")
    rep = sub.add_parser("replay", help="a session log as per-channel current series (CSV) and the drive it applied")
    rep.add_argument("--log", type=Path, required=True, help="session log (JSON lines)")
    add_output_arguments(rep, default_out="runs/hardware")


def run(args: argparse.Namespace) -> dict:
    return _play(args) if args.action == "play" else _replay(args)


def _docked(text: str | None, modules: int):
    if text is None:
        return None
    from puzzlebot.cli import UsageError

    parts = [s.strip() for s in text.split(",")]
    try:
        docked = tuple(None if s in ("-", "") else int(s) for s in parts)
    except ValueError:
        raise UsageError(f"--docked = {text!r} is invalid; valid: one limb slot (0-3) or '-' per module") from None
    if len(docked) != modules:
        raise UsageError(f"--docked = {text!r} is invalid; valid: {modules} comma-separated entries (one per module)")
    return docked


def _check(option: str, value: float, lo: float, hi: float, *, lo_open=False, hi_open=False, why: str = ""):
    """UsageError naming `option`, its value and the interval unless the value lies in it (NaN never does)."""
    from models.errors import ParameterError, check_range
    from puzzlebot.cli import UsageError

    try:
        check_range(option, value, lo, hi, lo_open=lo_open, hi_open=hi_open)
    except ParameterError as exc:
        raise UsageError(f"{exc}{why}") from None


def _play(args: argparse.Namespace) -> dict:
    from puzzlebot.cli import UsageError
    from sim_env.actuation import WireParams
    from sim_env.gait import GaitParams
    from sim_env.hardware import HardwareError, PortError
    from sim_env.hardware.bridge import GAITS, SIM_PORTS, Bridge, ChannelMap, Limits
    from sim_env.hardware.clock import clock_for
    from sim_env.hardware.protocol import MAX_MA

    if args.port is None and not args.dry_run:
        raise UsageError("--port is required (a serial port, a pyserial URL, or 'sim'), unless --dry-run")
    if args.cycles < 0:
        raise UsageError(f"--cycles = {args.cycles} is invalid; valid range: [0, inf)")
    period = GaitParams().period if args.period is None else args.period
    current = WireParams().current if args.current is None else args.current
    # Every number is checked before the port is opened: a bad one must not reach the board, not even as HELLO.
    amps = " A (the most the protocol's u16 mA field carries)"
    _check("--period", period, 0, math.inf, lo_open=True, hi_open=True, why=" s")
    _check("--current", current, 0, MAX_MA / 1000, why=amps)
    if args.max_current is not None:
        _check("--max-current", args.max_current, 0, MAX_MA / 1000, why=amps)
    if args.max_on_time is not None:
        _check("--max-on-time", args.max_on_time, 0, math.inf, lo_open=True, hi_open=True, why=" s")
    if args.min_off_time is not None:
        _check("--min-off-time", args.min_off_time, 0, math.inf, hi_open=True, why=" s")
    if args.max_duty is not None:
        _check("--max-duty", args.max_duty, 0, 1, lo_open=True)
    _check("--modules", args.modules, 1, math.inf, hi_open=True)
    _check("--baud", args.baud, 1, math.inf, hi_open=True, why=" bit/s")
    port = None if args.dry_run else args.port
    sim = port is None or port in SIM_PORTS
    scale = args.time_scale if args.time_scale is not None else (math.inf if sim else 1.0)
    if not sim and scale != 1.0:
        raise UsageError(f"--time-scale = {scale} is invalid on a real port; valid: 1 (the default)")
    if not scale > 0:
        raise UsageError(f"--time-scale = {scale} is invalid; valid range: (0, inf]")
    cmap = ChannelMap(modules=args.modules, docked=_docked(args.docked, args.modules),
                      passive=(1,) if args.scenario == "single" and args.modules > 1 else ())
    given = {"max_current": args.max_current, "max_on_time": args.max_on_time, "min_off_time": args.min_off_time,
             "max_duty": args.max_duty}
    limits = Limits(**{k: v for k, v in given.items() if v is not None})
    log_path = args.log or args.out / "hardware.jsonl"
    # SIGTERM (a kill, a CI timeout) takes the same way out as Ctrl-C: stop-all, then exit.
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    bridge, failure, code = None, None, 1
    try:
        bridge = Bridge.open(port, log_path, clock=clock_for(scale), channel_map=cmap, limits=limits, baud=args.baud)
        with bridge:
            bridge.play(GAITS[args.gait], period=period, cycles=args.cycles, current=current)
    except HardwareError as exc:
        if bridge is None and isinstance(exc, PortError):  # the port given cannot be opened: bad input
            raise UsageError(str(exc)) from None
        failure = f"{type(exc).__name__}: {exc}"
    except KeyboardInterrupt:
        failure, code = "interrupted (Ctrl-C or SIGTERM)", 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    if failure:
        logging.getLogger("puzzlebot.hardware").error("%s; stop-all sent; log: %s", failure, log_path)
    if bridge is None:  # failed while connecting: Bridge.open closed its own session
        return {"port": port, "ok": False, "error": failure, "log": str(log_path), "_exit_code": code}
    result = {**bridge.summary(), "gait": args.gait, "cycles": args.cycles, "period_s": period,
              "current_a": current, "virtual_time": math.isinf(scale),
              "time_scale": None if math.isinf(scale) else scale, "board": bridge.info, "log": str(log_path),
              "ok": bridge.error is None and bool(bridge.final_all_off)}
    if args.dry_run:
        result["sequence"] = _sequence(log_path, cmap.board_channels, len(GAITS[args.gait]))
        if not args.json:
            for step in result["sequence"]:
                print(f"t={step['t']:.3f} s  " + "  ".join(f"ch{c}={a:.3f} A" for c, a in step["on"].items()))
    result["_exit_code"] = 0 if result["ok"] else code
    return result


def _sequence(log_path: Path, channels: int, states: int) -> list[dict]:
    """The first cycle's commands of a (dry-run) log: time and the channels on."""
    from sim_env.hardware.log import replay

    r = replay(log_path, channels)
    return [{"t": float(t), "on": {c: float(a) for c, a in enumerate(row) if a > 0}}
            for t, row in zip(r.command_t[:states], r.command[:states])]


def _replay(args: argparse.Namespace) -> dict:
    import csv
    import io

    from puzzlebot.cli import UsageError
    from puzzlebot.io import write_json_atomic, write_text_atomic
    from sim_env.hardware.log import replay

    if not args.log.is_file():
        raise UsageError(f"--log = {str(args.log)!r} is invalid; valid: an existing session log (JSON lines)")
    r = replay(args.log)
    args.out.mkdir(parents=True, exist_ok=True)
    csv_path = args.out / "replay_currents.csv"
    with io.StringIO(newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s"] + [f"ch{c}_a" for c in range(r.current.shape[1])]
                   + [f"ch{c}_activation" for c in range(r.current.shape[1])])
        for t, cur, act in zip(r.t, r.current, r.activation):
            w.writerow([f"{t:.6f}"] + [f"{x:.3f}" for x in cur] + [f"{x:.5f}" for x in act])
        write_text_atomic(csv_path, fh.getvalue())
    limits = [e for e in r.events if e.get("event") == "limit"]
    result = {"log": str(args.log), "samples": len(r.t), "commands": len(r.command_t),
              "channels": r.current.shape[1], "drive_effects": r.drive_effects(),
              "limit_events": len(limits), "errors": [e["message"] for e in r.events if e.get("event") == "error"],
              "files": [str(csv_path)]}
    result["files"].append(str(write_json_atomic(args.out / "replay.json", result)))
    return result
