"""The `puzzlebot` command line.

Every sub-command lives in its own module under `puzzlebot.commands` and
exposes `HELP`, `add_arguments(parser)` and `run(args) -> dict`. Commands that
compute something get `--out DIR` and `--json` from here: with `--json`, the
dict that `run` returns is the only thing printed on stdout; logs and progress
bars go to stderr.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import traceback
from pathlib import Path

from puzzlebot import __version__
from puzzlebot.io import dumps, setup_logging

log = logging.getLogger("puzzlebot")

# name -> module; the order is the order of `puzzlebot --help`.
COMMANDS = {
    "topology": "puzzlebot.commands.topology",
    "simulate": "puzzlebot.commands.simulate",
    "calibrate": "puzzlebot.commands.calibrate",
    "gait": "puzzlebot.commands.gait",
    "hardware": "puzzlebot.commands.hardware",
    "bench": "puzzlebot.commands.bench",
    "demo": "puzzlebot.commands.demo",
    "optimize": "puzzlebot.commands.optimize",
}


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="puzzlebot", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"puzzlebot {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="debug logging on stderr, and the traceback of an input error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def _output_dir(text: str) -> Path:
    # Refused here, before any work: the command would otherwise meet the file only when it writes, after its
    # solves, and die with a FileExistsError traceback.
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"--out {text} is a file; valid: a directory (made if missing)")
    return path


def input_file(option: str):
    """An argparse type for an input file: refused at parse time if it is not an existing file."""
    def parse(text: str) -> Path:
        path = Path(text)
        if not path.is_file():
            raise argparse.ArgumentTypeError(f"{option} {text}: no such file")
        return path
    parse.__name__ = "file"
    return parse


def output_file(text: str) -> Path:
    """An `--out FILE` argument: refused before any work if it names a directory."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"--out {text} is a directory; valid: a file path, e.g. m.json")
    return path


def add_output_arguments(parser: argparse.ArgumentParser, default_out: str) -> None:
    """The `--out DIR` and `--json` pair shared by every computing command."""
    parser.add_argument("--out", type=_output_dir, default=Path(default_out),
                        help=f"directory for the files written (default: {default_out})")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object on stdout and nothing else there")


def print_summary(result: dict) -> None:
    """Human-readable key: value lines for the scalar entries of a result."""
    for key, value in result.items():
        if isinstance(value, (str, int, float, bool)) or value is None:
            print(f"{key}: {value}")
        elif isinstance(value, list) and key == "files":
            for f in value:
                print(f"wrote {f}")


def _prog(args: argparse.Namespace) -> str:
    """The command as argparse names it in its own errors: 'puzzlebot bench fem', 'puzzlebot simulate'."""
    sub = getattr(args, "target", None) or getattr(args, "action", None)
    return f"puzzlebot {args.command}" + (f" {sub}" if sub else "")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    # Nothing but the JSON object may reach stdout: send stray prints to stderr.
    real_stdout = sys.stdout
    if getattr(args, "json", False):
        sys.stdout = sys.stderr
    try:
        result = args._run(args)
    except UsageError as exc:
        sys.stdout = real_stdout
        print(f"{_prog(args)}: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        # Input validation at the library boundary raises ValueError with the
        # parameter, its value and the valid range; show that, not a traceback.
        # A ValueError can also be a bug deep inside: -v shows where it came from.
        sys.stdout = real_stdout
        if args.verbose:
            traceback.print_exc()
        print(f"{_prog(args)}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        sys.stdout = real_stdout
    exit_code = int(result.pop("_exit_code", 0)) if isinstance(result, dict) else 0
    if getattr(args, "json", False):
        print(dumps(result))
    elif isinstance(result, dict):
        print_summary(result)
    return exit_code


if __name__ == "__main__":
    sys.exit(main())
