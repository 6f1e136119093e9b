"""Slip of docked modules during a gait: the versioned JSON format and the import of the gait's CSV.

Format `puzzlebot-slip`, version 1 (JSON object; lengths in mm, times in s, currents in A):

    {
      "format": "puzzlebot-slip",
      "version": 1,
      "scenario": "collective",                   # "collective" (both modules run the gait) or "single"
      "gait": {"period_s": 4.0,                   # commanded seconds per gait cycle
               "current_a": 0.5},                 # limb SMA current, A
      "cycles": [1, 2, 3, 4],                     # after which cycles slip was read (increasing, >= 1)
      "noise_mm": 0.05,                           # optional: default slip uncertainty (1 sigma)
      "positions": [
        {"name": "outer_1",                       # docking position along the shared edge
         "slip_mm": [1.0, 1.1, 1.2, 1.3],         # one value per entry of "cycles", mm
         "sigma_mm": 0.05}                        # optional: this position's uncertainty, mm
      ],
      "notes": "free text"                        # optional
    }

Slip is the male tab's displacement out of its slot along the pull-out
direction, measured from the docked rest state (`sim_env.metrics.slip`);
the positions are numbered along the shared edge (`outer_1`, `inner_2`,
`inner_3`, `outer_4` for the pair of `puzzlebot gait`); a file may hold any
subset of them. Every position needs an uncertainty, its own `sigma_mm` or
the file's `noise_mm`: the one-sigma error of each slip value. A malformed
file raises `models.measurement.MeasurementError` naming the field.

CSV import (`from_gait_csv`): the table `puzzlebot gait` writes
(`gait_<scenario>.csv`: a `cycle` column and one `<position>_slip_mm` column
per position; other columns are ignored). Row 0 (after settling, before the
first cycle) is dropped; the gait settings, which the table does not hold,
are given separately.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.measurement import (MeasurementError, _number, _require, check_header, csv_number, entries, entry_sigma,
                                file_noise, positive, read_json)

FORMAT = "puzzlebot-slip"
VERSION = 1
SCENARIOS = ("collective", "single")
"""The same as `sim_env.gait.SCENARIOS` (this module must not import sim_env; a test checks they agree)."""
SLIP_SUFFIX = "_slip_mm"


@dataclass(frozen=True, eq=False)
class SlipMeasurement:
    """Slip per docking position after a sequence of gait cycles (mm), with the gait's settings."""

    scenario: str
    period: float
    """Commanded seconds per gait cycle."""
    current: float
    """Limb SMA current, A."""
    cycles: tuple[int, ...]
    """The cycles after which slip was read, increasing, >= 1."""
    positions: tuple[str, ...]
    slip: np.ndarray
    """(cycles, positions) slip, mm."""
    sigma: np.ndarray
    """(positions,) one-sigma uncertainty of each slip value, mm."""
    notes: str = ""

    def to_json(self) -> dict:
        """The format's JSON object (per-position sigma always written)."""
        return {"format": FORMAT, "version": VERSION, "scenario": self.scenario,
                "gait": {"period_s": self.period, "current_a": self.current}, "cycles": list(self.cycles),
                "positions": [{"name": n, "slip_mm": self.slip[:, j].tolist(), "sigma_mm": float(self.sigma[j])}
                              for j, n in enumerate(self.positions)],
                "notes": self.notes}

    def save(self, path) -> Path:
        from puzzlebot.io import write_json_atomic

        return write_json_atomic(path, self.to_json())


def from_json(obj) -> SlipMeasurement:
    """Validate a parsed JSON object of the format and build the SlipMeasurement."""
    check_header(obj, FORMAT, VERSION)
    scenario = _require(obj, "scenario", "", str)
    if scenario not in SCENARIOS:
        raise MeasurementError("scenario", f"{scenario!r}; expected one of {SCENARIOS}")
    gait = _require(obj, "gait", "", dict)
    for key in ("period_s", "current_a"):
        if key not in gait:
            raise MeasurementError(f"gait.{key}", "missing")
    period = positive("gait.period_s", gait["period_s"])
    current = positive("gait.current_a", gait["current_a"])
    cycles = _require(obj, "cycles", "", list)
    if not cycles:
        raise MeasurementError("cycles", "is empty; give the cycles after which slip was read")
    for i, c in enumerate(cycles):
        if isinstance(c, bool) or not isinstance(c, int) or c < 1:
            raise MeasurementError(f"cycles[{i}]", f"{c!r} is not a cycle number (an integer >= 1)")
    if any(b <= a for a, b in zip(cycles, cycles[1:])):
        raise MeasurementError("cycles", f"{cycles} is not strictly increasing")
    noise = file_noise(obj)
    names, slips, sig = [], [], []
    for where, p in entries(obj, "positions", "name", "position"):
        names.append(p["name"])
        values = _require(p, "slip_mm", where, list)
        if len(values) != len(cycles):
            raise MeasurementError(f"{where}.slip_mm", f"has {len(values)} values; expected one per cycle "
                                                       f"({len(cycles)})")
        slips.append([_number(f"{where}.slip_mm[{c}]", v) for c, v in enumerate(values)])
        sig.append(entry_sigma(p, where, noise))
    return SlipMeasurement(scenario=scenario, period=period, current=current, cycles=tuple(cycles),
                           positions=tuple(names), slip=np.array(slips).T, sigma=np.array(sig),
                           notes=str(obj.get("notes", "")))


def load(path) -> SlipMeasurement:
    """Read and validate a slip measurement JSON file."""
    return from_json(read_json(path))


def from_gait_csv(path, period: float, current: float, noise_mm: float, scenario: str | None = None
                  ) -> SlipMeasurement:
    """Import a `puzzlebot gait` table (see the module docstring); scenario default: from `gait_<scenario>.csv`."""
    path = Path(path)
    if scenario is None:
        stem = path.stem.removeprefix("gait_")
        if stem not in SCENARIOS:
            raise MeasurementError("scenario", f"not given, and the file name {path.name!r} is not "
                                               f"gait_<scenario>.csv with a scenario in {SCENARIOS}")
        scenario = stem
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
        header = reader.fieldnames or []
    if not rows:
        raise MeasurementError("(csv)", f"{path} has no data rows")
    names = [c.removesuffix(SLIP_SUFFIX) for c in header if c.endswith(SLIP_SUFFIX)]
    if "cycle" not in header or not names:
        raise MeasurementError("(csv column) cycle" if "cycle" not in header else f"(csv column) *{SLIP_SUFFIX}",
                               f"missing; the header must hold 'cycle' and one '<position>{SLIP_SUFFIX}' "
                               f"per position")

    num = csv_number
    cycles, slips = [], []
    for line, row in enumerate(rows, start=2):
        c = num(row, line, "cycle")
        if c != int(c):
            raise MeasurementError(f"(csv line {line}) cycle", f"{row['cycle']!r} is not an integer")
        if c >= 1:
            cycles.append(int(c))
            slips.append([num(row, line, n + SLIP_SUFFIX) for n in names])
    obj = {"format": FORMAT, "version": VERSION, "scenario": scenario,
           "gait": {"period_s": period, "current_a": current}, "cycles": cycles, "noise_mm": noise_mm,
           "positions": [{"name": n, "slip_mm": [s[j] for s in slips]} for j, n in enumerate(names)],
           "notes": f"imported from {path.name}"}
    return from_json(obj)
