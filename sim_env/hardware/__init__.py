"""The optional SMA hardware bridge: the gaits and env actions on a real driver board, safely.

`protocol` (the versioned serial frames), `board` (a simulated board: thermal lag,
watchdog, faults), `bridge` (the host: channel map, limits, heartbeat, stop-all),
`log` (the JSON-lines session log and its replay). A real port needs pyserial
(`pip install puzzlebot[hardware]`), imported only when such a port is opened.
See docs/hardware.md.
"""

from sim_env.hardware.board import SimPort, SimulatedBoard, serve_pty
from sim_env.hardware.bridge import Bridge, ChannelMap, Limits
from sim_env.hardware.clock import VirtualClock, WallClock
from sim_env.hardware.log import Replay, read_log, replay
from sim_env.hardware.protocol import (BoardFault, FrameError, HardwareError, NoReply, PortError, UnexpectedReply,
                                       VersionMismatch)

__all__ = ["BoardFault", "Bridge", "ChannelMap", "FrameError", "HardwareError", "Limits", "NoReply", "PortError",
           "Replay", "SimPort", "SimulatedBoard", "UnexpectedReply", "VersionMismatch", "VirtualClock", "WallClock",
           "read_log", "replay", "serve_pty"]
