"""Marker measurements of a docking specimen: the versioned JSON format and the CSV import.

Format `puzzlebot-measurement`, version 1 (JSON object; lengths in mm, currents in A):

    {
      "format": "puzzlebot-measurement",
      "version": 1,
      "specimen": {
        "position": "upper",                      # docking position, "upper" or "lower"
        "design": [5, 5, 5, 5, 5, 5, 5, 5],       # [h1, h2, h3, w1..w5], mm
        "nominal": {"lattice_beam_mm": 0.95}      # optional: the parameters the specimen was made to
      },
      "actuation": {"currents_a": [0.2, 0.35]},   # one or more current levels, A, in the order applied
      "noise_mm": 0.02,                           # optional: default marker uncertainty (1 sigma, per axis)
      "markers": [
        {"id": "L1",
         "reference": [x, y],                     # at rest, in the tab frame, mm
         "measured": [[x, y], [x, y]],            # one position per current level, mm
         "sigma_mm": 0.028}                       # optional: this marker's uncertainty, mm (below)
      ],
      "scale_bar": {                              # optional: a rigid bar beside the specimen (below)
        "length_mm": 20.0, "angle_deg": 0.0,      # its true length and direction in the tab frame
        "reference": [[x, y], [x, y]],            # its two ends at rest, mm
        "measured": [[[x, y], [x, y]], ...],      # its two ends at each current level, mm
        "sigma_mm": 0.028},                       # optional, as a marker's
      "notes": "free text"                        # optional
    }

The current levels are applied in their listed order, one after the other
from rest, each held while its image is taken; a level may come back on the
way down ([0.2, 0.3, 0.2]), which is how friction shows: a loop's two
readings at one current differ by its hysteresis. (A CSV table holds each
current once; a loop needs the JSON format.)

The tab frame is `models.mechanism`'s: origin at the middle of the neck line,
x along the edge, y toward the free end. Every marker needs an uncertainty,
either its own `sigma_mm` or the file's `noise_mm`; nothing is guessed. It is
the one-sigma uncertainty of each coordinate of the marker's *displacement*
(measured minus reference), i.e. of both readings combined: sqrt(2) times the
reading noise when the two images are equally sharp.
A malformed file raises `MeasurementError` naming the field.

The scale bar is a ruler (or any rigid part of known length) lying still in
the camera's view, read in every image like the markers. It moves with no
load, so it measures the camera alone: its length and direction in the
reference image give the camera's scale and rotation, its ends' apparent
motion between images the frame offset. Without it those look like physics
(a weaker SMA and a camera that shrinks every displacement are the same
thing to the markers). The markers' reference positions are taken to be in
the tab frame (registered to the design), so the camera shows in
displacements and in the bar only.

CSV import (`from_csv`): one row per marker and level, with the header
`marker,current_a,x_ref_mm,y_ref_mm,x_mm,y_mm[,sigma_mm]`; the specimen
(position, design) is given separately, since a marker table does not hold it.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "puzzlebot-measurement"
VERSION = 1
POSITIONS = ("upper", "lower")
CSV_COLUMNS = ("marker", "current_a", "x_ref_mm", "y_ref_mm", "x_mm", "y_mm")


class MeasurementError(ValueError):
    """A measurement file or table that does not follow the format; the message names the field."""

    def __init__(self, field_: str, problem: str):
        self.field = field_
        super().__init__(f"measurement field '{field_}': {problem}")


@dataclass(frozen=True, eq=False)
class Measurement:
    """Reference and measured marker positions of one specimen at one or more current levels (mm, A)."""

    position: str
    design: tuple[float, ...]
    """[h1, h2, h3, w1..w5], mm."""
    currents: tuple[float, ...]
    """Current level of each measured state, A."""
    marker_ids: tuple[str, ...]
    reference: np.ndarray
    """(markers, 2) positions at rest, tab frame, mm."""
    measured: np.ndarray
    """(levels, markers, 2) positions at each level, mm."""
    sigma: np.ndarray
    """(markers,) one-sigma uncertainty of each coordinate of a marker's displacement, mm."""
    nominal: dict = field(default_factory=dict)
    notes: str = ""
    scale_bar: "ScaleBar | None" = None

    @property
    def displacement(self) -> np.ndarray:
        """(levels, markers, 2) measured displacement, mm."""
        return self.measured - self.reference[None]

    def to_json(self) -> dict:
        """The format's JSON object (per-marker sigma always written)."""
        return {
            "format": FORMAT, "version": VERSION,
            "specimen": {"position": self.position, "design": list(self.design), "nominal": dict(self.nominal)},
            "actuation": {"currents_a": list(self.currents)},
            "markers": [{"id": m, "reference": self.reference[i].tolist(),
                         "measured": self.measured[:, i].tolist(), "sigma_mm": float(self.sigma[i])}
                        for i, m in enumerate(self.marker_ids)],
            "notes": self.notes,
            **({"scale_bar": self.scale_bar.to_json()} if self.scale_bar is not None else {}),
        }

    def save(self, path) -> Path:
        from puzzlebot.io import write_json_atomic

        return write_json_atomic(path, self.to_json())


@dataclass(frozen=True, eq=False)
class ScaleBar:
    """A rigid bar of known length lying still beside the specimen, read in every image (see the module doc)."""

    length: float
    """True length, mm."""
    angle_deg: float
    """True direction in the tab frame, degrees from x."""
    reference: np.ndarray
    """(2, 2) its ends read at rest, mm."""
    measured: np.ndarray
    """(levels, 2, 2) its ends read at each level, mm."""
    sigma: float
    """One-sigma uncertainty of each coordinate of a difference of two readings, mm (as a marker's)."""

    @property
    def vector(self) -> np.ndarray:
        """The bar's true end-to-end vector in the tab frame, mm."""
        a = np.radians(self.angle_deg)
        return self.length * np.array([np.cos(a), np.sin(a)])

    def to_json(self) -> dict:
        return {"length_mm": self.length, "angle_deg": self.angle_deg, "reference": self.reference.tolist(),
                "measured": self.measured.tolist(), "sigma_mm": self.sigma}


def _scale_bar(obj: dict, levels: int, default_sigma) -> ScaleBar:
    where = "scale_bar"
    bar = _require(obj, where, "", dict)
    length = positive(f"{where}.length_mm", _require(bar, "length_mm", where, object))
    angle = _number(f"{where}.angle_deg", bar.get("angle_deg", 0.0))
    ends = lambda name, v: np.array([_point(f"{name}[{k}]", p) for k, p in enumerate(v)])  # noqa: E731
    ref = _require(bar, "reference", where, list)
    if len(ref) != 2:
        raise MeasurementError(f"{where}.reference", f"has {len(ref)} points; expected its two ends")
    meas = _require(bar, "measured", where, list)
    if len(meas) != levels:
        raise MeasurementError(f"{where}.measured", f"has {len(meas)} entries; expected one per current level "
                                                    f"({levels})")
    for k, m in enumerate(meas):
        if not isinstance(m, list) or len(m) != 2:
            raise MeasurementError(f"{where}.measured[{k}]", f"{m!r} is not a pair of ends [[x, y], [x, y]]")
    return ScaleBar(length=length, angle_deg=angle, reference=ends(f"{where}.reference", ref),
                    measured=np.array([ends(f"{where}.measured[{k}]", m) for k, m in enumerate(meas)]),
                    sigma=entry_sigma(bar, where, default_sigma))


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise MeasurementError(name, f"{value!r} is not a finite number")
    return float(value)


def _point(name: str, value) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise MeasurementError(name, f"{value!r} is not a pair [x, y] of numbers in mm")
    return np.array([_number(f"{name}[{k}]", v) for k, v in enumerate(value)])


_KINDS = {dict: "object", list: "array", str: "string"}


def _require(obj: dict, key: str, where: str, kind):
    name = f"{where}.{key}" if where else key
    if key not in obj:
        raise MeasurementError(name, "missing")
    if not isinstance(obj[key], kind):
        raise MeasurementError(name, f"{obj[key]!r} is not a JSON {_KINDS.get(kind, kind.__name__)}")
    return obj[key]


def check_header(obj, fmt: str, version: int) -> dict:
    """`obj` if it is a JSON object of format `fmt` at `version`, else MeasurementError naming the field."""
    if not isinstance(obj, dict):
        raise MeasurementError("(top level)", "is not a JSON object")
    if obj.get("format") != fmt:
        raise MeasurementError("format", f"{obj.get('format')!r}; expected {fmt!r}")
    if obj.get("version") != version:
        raise MeasurementError("version", f"{obj.get('version')!r}; this reader knows version {version}")
    return obj


def positive(name: str, value) -> float:
    """A finite number > 0, else MeasurementError naming the field."""
    if not _number(name, value) > 0:
        raise MeasurementError(name, f"{value!r}; must be > 0")
    return float(value)


def entries(obj: dict, key: str, id_key: str, what: str) -> list[tuple[str, dict]]:
    """The non-empty array `key` of objects, each with a string `id_key` unique among them: (where, entry)."""
    items = _require(obj, key, "", list)
    if not items:
        raise MeasurementError(key, "is empty")
    seen = []
    for i, e in enumerate(items):
        where = f"{key}[{i}]"
        if not isinstance(e, dict):
            raise MeasurementError(where, "is not an object")
        name = _require(e, id_key, where, str)
        if name in seen:
            raise MeasurementError(f"{where}.{id_key}", f"{name!r} repeats an earlier {what}'s {id_key}")
        seen.append(name)
    return [(f"{key}[{i}]", e) for i, e in enumerate(items)]


def file_noise(obj: dict) -> float | None:
    """The file's default uncertainty `noise_mm` (> 0), or None."""
    noise = obj.get("noise_mm")
    return None if noise is None else positive("noise_mm", noise)


def csv_number(row: dict, line: int, col: str) -> float:
    """A CSV cell as a number, else MeasurementError naming the line and the column."""
    try:
        return float(row[col])
    except (TypeError, ValueError):
        raise MeasurementError(f"(csv line {line}) {col}", f"{row[col]!r} is not a number") from None


def entry_sigma(entry: dict, where: str, default) -> float:
    """An entry's `sigma_mm`, or the file's `noise_mm` default; one of them must be there, > 0."""
    s = entry.get("sigma_mm", default)
    if s is None:
        raise MeasurementError(f"{where}.sigma_mm", "missing, and the file gives no 'noise_mm' default")
    return positive(f"{where}.sigma_mm", s)


def read_json(path):
    """The parsed JSON of a measurement file, or MeasurementError saying it is not JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise MeasurementError("(file)", f"{path} is not valid JSON: {exc}") from None


def _check_eq5(design: tuple[float, ...]) -> None:
    # A specimen's design that breaks Eq. 5 has no model: say so here, not as a failed solve of every effect.
    from models.lattice import Design, DesignError, check_design

    try:
        check_design(Design.from_vector(design))
    except DesignError as exc:
        raise MeasurementError("specimen.design", f"{list(design)}: {exc}") from None


def from_json(obj) -> Measurement:
    """Validate a parsed JSON object of the format and build the Measurement."""
    check_header(obj, FORMAT, VERSION)
    spec = _require(obj, "specimen", "", dict)
    position = _require(spec, "position", "specimen", str)
    if position not in POSITIONS:
        raise MeasurementError("specimen.position", f"{position!r}; expected one of {POSITIONS}")
    design = _require(spec, "design", "specimen", list)
    if len(design) != 8:
        raise MeasurementError("specimen.design", f"has {len(design)} values; expected 8 ([h1, h2, h3, w1..w5], mm)")
    design = tuple(_number(f"specimen.design[{i}]", v) for i, v in enumerate(design))
    _check_eq5(design)
    nominal = spec.get("nominal", {})
    if not isinstance(nominal, dict):
        raise MeasurementError("specimen.nominal", f"{nominal!r} is not an object")
    act = _require(obj, "actuation", "", dict)
    currents = _require(act, "currents_a", "actuation", list)
    if not currents:
        raise MeasurementError("actuation.currents_a", "is empty; give one or more current levels in A")
    currents = tuple(_number(f"actuation.currents_a[{i}]", c) for i, c in enumerate(currents))
    if any(c <= 0 for c in currents):
        raise MeasurementError("actuation.currents_a", f"{list(currents)}; every level must be > 0 A")
    noise = file_noise(obj)
    ids, ref, meas, sig = [], [], [], []
    for where, m in entries(obj, "markers", "id", "marker"):
        ids.append(m["id"])
        ref.append(_point(f"{where}.reference", _require(m, "reference", where, list)))
        levels = _require(m, "measured", where, list)
        if len(levels) != len(currents):
            raise MeasurementError(f"{where}.measured", f"has {len(levels)} positions; expected one per current "
                                                        f"level ({len(currents)})")
        meas.append([_point(f"{where}.measured[{k}]", p) for k, p in enumerate(levels)])
        sig.append(entry_sigma(m, where, noise))
    bar = _scale_bar(obj, len(currents), noise) if "scale_bar" in obj else None
    return Measurement(position=position, design=design, currents=currents, marker_ids=tuple(ids),
                       reference=np.array(ref), measured=np.array(meas).transpose(1, 0, 2), sigma=np.array(sig),
                       nominal=dict(nominal), notes=str(obj.get("notes", "")), scale_bar=bar)


def load(path) -> Measurement:
    """Read and validate a measurement JSON file."""
    return from_json(read_json(path))


def from_csv(path, position: str, design, noise_mm: float | None = None) -> Measurement:
    """Import a marker table (see the module docstring) for a specimen at `position` with `design` (8 values, mm)."""
    path = Path(path)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise MeasurementError("(csv)", f"{path} has no data rows")
    missing = [c for c in CSV_COLUMNS if c not in rows[0]]
    if missing:
        raise MeasurementError(f"(csv column) {missing[0]}", f"missing; the header must hold {', '.join(CSV_COLUMNS)}")

    num = csv_number
    currents, markers = [], {}
    for line, row in enumerate(rows, start=2):
        c = num(row, line, "current_a")
        if c not in currents:
            currents.append(c)
        ref = [num(row, line, "x_ref_mm"), num(row, line, "y_ref_mm")]
        m = markers.setdefault(row["marker"], {"reference": ref, "levels": {}})
        if ref != m["reference"]:
            raise MeasurementError(f"(csv line {line}) x_ref_mm, y_ref_mm",
                                   f"{ref} for marker {row['marker']!r}, whose earlier rows give {m['reference']}: "
                                   "a marker has one reference position")
        if c in m["levels"]:
            raise MeasurementError(f"(csv line {line}) marker", f"{row['marker']!r} at {c} A appears twice")
        m["levels"][c] = [num(row, line, "x_mm"), num(row, line, "y_mm")]
        if row.get("sigma_mm") not in (None, ""):
            sigma = num(row, line, "sigma_mm")
            if m.setdefault("sigma_mm", sigma) != sigma:
                raise MeasurementError(f"(csv line {line}) sigma_mm",
                                       f"{sigma} for marker {row['marker']!r}, whose earlier rows give "
                                       f"{m['sigma_mm']}: the format has one sigma per marker")
    obj = {"format": FORMAT, "version": VERSION,
           "specimen": {"position": position, "design": [float(v) for v in design]},
           "actuation": {"currents_a": currents}, "markers": [], "notes": f"imported from {path.name}"}
    if noise_mm is not None:
        obj["noise_mm"] = noise_mm
    for mid, m in markers.items():
        lost = [c for c in currents if c not in m["levels"]]
        if lost:
            raise MeasurementError("(csv) marker", f"{mid!r} has no row at {lost[0]} A")
        entry = {"id": mid, "reference": m["reference"], "measured": [m["levels"][c] for c in currents]}
        if "sigma_mm" in m:
            entry["sigma_mm"] = m["sigma_mm"]
        obj["markers"].append(entry)
    return from_json(obj)
