"""`puzzlebot bench TARGET`: benchmarks of speed and accuracy, measured in one run.

Each target is a module under `puzzlebot.benchmarks` with `HELP`, an optional
`add_arguments(parser)` and `run(args) -> dict`. Benchmarks report medians of
warm runs and ratios against a peer measured in the same run: this machine is
shared and noisy, so absolute seconds from different runs do not compare.
"""

from __future__ import annotations

import argparse
import importlib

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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    sub = parser.add_subparsers(dest="target", required=True, metavar="TARGET")
    for name, module_name in BENCHES.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        add_output_arguments(p, default_out=f"runs/bench-{name}")
        p.add_argument("--repeats", type=int, default=5, help="warm runs per case (median reported)")
        if hasattr(module, "add_arguments"):
            module.add_arguments(p)
        p.set_defaults(_bench=module.run)


def run(args: argparse.Namespace) -> dict:
    return args._bench(args)
