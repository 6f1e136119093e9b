"""`puzzlebot demo`: the paper's pipeline end to end, with a report.

Stages run in order; each gets its own folder under --out and returns a
summary dict. A stage that fails is reported with its reason, the stages that
do not depend on it still run, and the exit code says whether all succeeded.
"""

from __future__ import annotations

import argparse
import logging
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

HELP = "run the whole pipeline (topology, ...) and write a report next to the paper's numbers"

log = logging.getLogger("puzzlebot.demo")


@dataclass(frozen=True)
class Stage:
    name: str
    run: Callable[[argparse.Namespace, Path, dict], dict]
    """(args, stage folder, results of earlier stages) -> summary."""
    needs: tuple[str, ...] = field(default=())


def _topology(args: argparse.Namespace, out: Path, done: dict) -> dict:
    from puzzlebot.commands.topology import compute

    ns = argparse.Namespace(solid="cube", curve="jigsaw", edge=150.0, A=None, C=None, theta=None, n=None,
                            construction=None, thickness=5.0, out=out)
    return compute(ns)


STAGES = (
    Stage("topology", _topology),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    p.add_argument("--quick", action="store_true", help="coarser meshes, fewer evaluations and cycles")
    add_output_arguments(p, default_out="runs/demo")


def run(args: argparse.Namespace) -> dict:
    from puzzlebot.io import write_json_atomic

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    done: dict[str, dict] = {}
    stages = []
    for stage in STAGES:
        t0 = time.perf_counter()
        missing = [n for n in stage.needs if n not in done]
        entry = {"name": stage.name, "ok": False, "seconds": 0.0}
        if missing:
            entry["error"] = f"skipped: needs {', '.join(missing)}, which failed"
        else:
            log.info("stage %s ...", stage.name)
            try:
                done[stage.name] = stage.run(args, out / stage.name, done)
                entry.update(ok=True, result=done[stage.name])
            except Exception as exc:  # a failed stage is reported, the others go on
                entry["error"] = f"{type(exc).__name__}: {exc}"
                log.error("stage %s failed:\n%s", stage.name, traceback.format_exc())
        entry["seconds"] = time.perf_counter() - t0
        log.info("stage %s: %s in %.1f s", stage.name, "ok" if entry["ok"] else "FAILED", entry["seconds"])
        stages.append(entry)
    summary = {"stages": stages, "ok": all(s["ok"] for s in stages)}
    write_json_atomic(out / "summary.json", summary)
    summary["files"] = [str(out / "summary.json")]
    summary["_exit_code"] = 0 if summary["ok"] else 1
    return summary
