"""The SMA hardware bridge on the simulated driver board (issue 9; protocol in docs/hardware.md).

Plays the rotation gait of two docked modules (paper section IV-C: one limb
after the other, the docked limbs idle) through the bridge, then a few
env-style actions (a current per limb, as a controller would send them, one
above the coil limit), on the simulated board in virtual time. Checks what
must hold: the board switched exactly the gait's channels, the coils'
activation is the first-order thermal lag of `models.sma`, the over-limit
action was clamped, and every output is off at the end. Writes the session
log (JSON lines), its replay as a figure of current and activation per
channel, and a summary.

    python examples/hardware_bridge.py --cycles 20 --out runs/example-hardware
"""

import argparse
from pathlib import Path

import numpy as np

from models.sma import SMAParams
from puzzlebot.io import write_json_atomic
from sim_env.gait import ROTATION
from sim_env.hardware import Bridge, SimulatedBoard, VirtualClock, replay
from sim_env.hardware.bridge import ChannelMap


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=20, help="rotation-gait cycles (default 20)")
    p.add_argument("--period", type=float, default=4.0, help="seconds per cycle (default 4)")
    p.add_argument("--out", type=Path, default=Path("runs/example-hardware"))
    p.add_argument("--smoke", action="store_true", help="2 cycles, for the test suite")
    args = p.parse_args(argv)
    cycles = 2 if args.smoke else args.cycles
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "session.jsonl"
    log.unlink(missing_ok=True)
    board = SimulatedBoard(clock=VirtualClock())
    cmap = ChannelMap()
    with Bridge.open("sim", log, board=board, channel_map=cmap) as bridge:
        gait = bridge.play(period=args.period, cycles=cycles, current=0.5)
    # A second session on the same log: a controller's actions, module 0's limb 2 over the coil limit.
    with Bridge.open("sim", log, board=board, channel_map=cmap) as bridge:
        applied = bridge.apply([0, 0, 1.6, 0, 0, 0, 0, 0.3])
        bridge.hold(1.0)
        bridge.apply(np.zeros(cmap.size))
    actions = bridge.summary()

    hold = args.period / len(ROTATION)
    expected = [tuple(int(round(1000 * a)) for a in cmap.to_board(cmap.gait_currents(s, 0.5)))
                for s in ROTATION] * cycles
    sets = [ma for _, source, ma in board.history if source == "set"]
    assert sets[:len(expected)] == expected, "the board switched the gait's channels, in order"
    assert applied[2] == SMAParams().max_current and actions["clamped"] == 1
    assert board.all_off and gait["final_all_off"] and actions["final_all_off"]
    r = replay(log, session=0)
    first = (r.t > 0) & (r.t < hold)  # channel 4 (module 1, limb 0) heats from t = 0 at 0.5 of the maximum
    lag = 0.5 * (1 - np.exp(-r.t[first] / SMAParams().tau_heat))
    assert np.allclose(r.activation[first, 4], lag, atol=1 / 65535)
    assert r.drive_effects() == {"current": 0.5, "period": args.period, "cycles": cycles}

    result = {"gait": gait, "actions": actions, "cycles": cycles, "drive_effects": r.drive_effects(),
              "samples": len(r.t), "log": str(log), "figure": str(_plot(r, args.out / "channels.png"))}
    write_json_atomic(args.out / "summary.json", result)
    print(f"gait: {cycles} cycles, {gait['frames_sent']} frames, drive {r.drive_effects()}; actions: "
          f"{actions['clamped']} clamped; all off at the end: {board.all_off}")
    return 0


def _plot(r, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    used = np.flatnonzero(r.command.any(axis=0))
    fig, axes = plt.subplots(len(used), 1, figsize=(7, 1.2 * len(used) + 0.6), sharex=True, squeeze=False)
    for ax, c in zip(axes[:, 0], used):
        ax.step(r.t, r.current[:, c], where="post", color="tab:red", lw=1, label="current, A")
        ax.plot(r.t, r.activation[:, c], color="tab:blue", lw=1, label="activation")
        ax.set_ylabel(f"ch{c}", rotation=0, ha="right")
        ax.set_ylim(-0.05, 1.05)
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel("t, s (board read-backs)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


if __name__ == "__main__":
    raise SystemExit(main())
