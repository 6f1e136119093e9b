"""`puzzlebot bench TARGET`: benchmarks of speed and accuracy, measured in one run.

Each target is a module under `puzzlebot.benchmarks` with `HELP`, an optional
`add_arguments(parser)`, `run(args) -> dict`, and optionally `REPEATS` (the
default of `--repeats`), `REPEATS_HELP` (what one repeat is) and
`EXTRA_PACKAGES` (packages beyond `puzzlebot.io.SOFTWARE_PACKAGES` whose
versions the record names). Benchmarks report medians of warm runs and ratios
against a peer measured in the same run: this machine is shared and noisy, so
absolute seconds from different runs do not compare.

`run` here is the one place that writes the result: `bench_<target>.json` in
`--out`, atomically, with the software record, the options of the run, its
start time and the load average before and after (`write_result`).
"""

from __future__ import annotations

import argparse
import importlib
import os
from datetime import datetime, timezone
from pathlib import Path

HELP = "run a benchmark (speed, accuracy against references and peers)"

# target -> module
BENCHES = {
    "topology": "puzzlebot.benchmarks.topology",
    "fem": "puzzlebot.benchmarks.fem",
    "optimizer": "puzzlebot.benchmarks.optimizer",
    "calibration": "puzzlebot.benchmarks.calibration",
    "gait": "puzzlebot.benchmarks.gait",
    "env": "puzzlebot.benchmarks.env",
}

DEFAULT_REPEATS = 5
DEFAULT_REPEATS_HELP = "timed warm runs per case, after an untimed warm-up; the median is reported"


def int_at_least(lo: int = 1):
    """An argparse type: an integer >= lo, refused at parse time, before any work (argparse's message
    names the option: "argument --repeats: 0 is outside the valid range [1, inf)")."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; valid range: [{lo}, inf)") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"{value} is outside the valid range [{lo}, inf)")
        return value
    parse.__name__ = "integer"  # argparse names the type in its own messages
    return parse


def positive_float():
    """An argparse type: a finite float > 0, refused at parse time (argparse names the option)."""
    import math

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number; valid range: (0, inf)") from None
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"{value} is outside the valid range (0, inf)")
        return value
    parse.__name__ = "number"
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    sub = parser.add_subparsers(dest="target", required=True, metavar="TARGET")
    for name, module_name in BENCHES.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        add_output_arguments(p, default_out=f"runs/bench-{name}")
        repeats = getattr(module, "REPEATS", DEFAULT_REPEATS)
        what = getattr(module, "REPEATS_HELP", DEFAULT_REPEATS_HELP)
        p.add_argument("--repeats", type=int_at_least(1), default=repeats,
                       help=f"{what} (default {repeats})")
        if hasattr(module, "add_arguments"):
            module.add_arguments(p)
        p.set_defaults(_bench=module.run, _bench_module=module)


def options_of(args: argparse.Namespace) -> dict:
    """The options a run used, as given on the command line (internal entries left out)."""
    return {k: v for k, v in vars(args).items() if not k.startswith("_") and k != "command"}


def result_path(args: argparse.Namespace) -> Path:
    return Path(args.out) / f"bench_{args.target}.json"


def _header(args: argparse.Namespace) -> dict:
    from puzzlebot.io import software_record

    software = software_record(getattr(getattr(args, "_bench_module", None), "EXTRA_PACKAGES", ()))
    return {"bench": args.target, "started_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "options": options_of(args), "loadavg_before": list(os.getloadavg()), "software": software}


def write_result(args: argparse.Namespace, result: dict, **extra) -> dict:
    """Write `result` with the run's header (software, options, start time, load average before and now)
    to `bench_<target>.json` atomically, and return what was written; `extra` entries (e.g. partial=True)
    are added. A target that rewrites its file as it goes (calibration's sweep) calls this too."""
    from puzzlebot.io import write_json_atomic

    header = getattr(args, "_bench_header", None)
    if header is None:
        header = args._bench_header = _header(args)
    path = result_path(args)
    files = [str(f) for f in result.get("files", [])]
    if str(path) not in files:
        files.append(str(path))
    record = {**header, **result, **extra, "loadavg_after": list(os.getloadavg()), "files": files}
    write_json_atomic(path, record)
    return record


def run(args: argparse.Namespace) -> dict:
    args._bench_header = _header(args)
    return write_result(args, args._bench(args))
