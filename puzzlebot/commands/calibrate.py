"""`puzzlebot calibrate ACTION`: the docking model against marker measurements.

Actions: `effects` (the registry), `synthesize` (a measurement file made with hidden effects),
`import` (a CSV marker table to the JSON format), `compare` (errors and the Fig. 5(b) figure),
`diagnose` (which effect explains the residual), `ladder` (the error after each effect added).
"""

from __future__ import annotations

import argparse

HELP = "compare the docking model with marker measurements, diagnose and add the missing effect"


def _data_args(p) -> None:
    p.add_argument("--data", required=True, help="measurement file (JSON, format puzzlebot-measurement v1)")
    p.add_argument("--config", default=None, help="model configuration (TOML: [model], [effects.NAME])")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    p = sub.add_parser("effects", help="list the registry of effects")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else there")
    p.set_defaults(_action=_effects)

    p = sub.add_parser("synthesize", help="write a measurement made by the model with hidden effects")
    p.add_argument("--effect", action="append", default=[], metavar="NAME=VALUE",
                   help="an effect to hide (NAME=VALUE or NAME.PARAM=VALUE); repeat for more")
    p.add_argument("--noise-mm", type=float, default=0.02, help="marker reading noise, one sigma, mm (default 0.02)")
    p.add_argument("--placement-mm", type=float, default=0.05, help="marker placement error, one sigma, mm")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--position", default="upper", choices=("upper", "lower"))
    p.add_argument("--design", default="5,5,5:5,5,5,5,5", help="'h1,h2,h3:w1,...,w5', mm")
    p.add_argument("--currents", default="0.2,0.3", help="current levels, A, comma-separated (default 0.2,0.3)")
    p.add_argument("--mesh-size", type=float, default=None, help="element size of the data's mesh, mm (default 0.6)")
    p.add_argument("--out", required=True, help="measurement file to write")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else there")
    p.set_defaults(_action=_synthesize)

    p = sub.add_parser("import", help="convert a CSV marker table to the measurement format")
    p.add_argument("--csv", required=True)
    p.add_argument("--position", required=True, choices=("upper", "lower"))
    p.add_argument("--design", required=True, help="'h1,h2,h3:w1,...,w5', mm")
    p.add_argument("--noise-mm", type=float, default=None, help="default marker sigma, mm, for rows without one")
    p.add_argument("--out", required=True, help="measurement file to write")
    p.add_argument("--json", action="store_true")
    p.set_defaults(_action=_import)

    for name, fn, text in (("compare", _compare, "errors of the model at every marker, and the figure"),
                           ("diagnose", _diagnose, "which effect explains the residual"),
                           ("ladder", _ladder, "the error after each effect added in turn")):
        p = sub.add_parser(name, help=text)
        _data_args(p)
        if name == "ladder":
            p.add_argument("--order", default=None, help="effects to add in this order (comma-separated); "
                                                          "default: the best next effect each time")
        add_output_arguments(p, default_out=f"runs/calibrate-{name}")
        p.set_defaults(_action=fn)


def run(args: argparse.Namespace) -> dict:
    return args._action(args)


def _effects(args) -> dict:
    from models.effects import describe

    return {"effects": describe()}


def _design(text):
    from models.lattice import Design

    return Design.parse(text).vector.tolist()


def _synthesize(args) -> dict:
    from models.docking_calibration import DATA_MESH, synthesize
    from models.effects import parse_assignment

    values = {}
    for e in args.effect:
        values.update(parse_assignment(e))
    try:
        currents = tuple(float(c) for c in args.currents.split(","))
    except ValueError:
        raise ValueError(f"--currents = {args.currents!r} is invalid; valid: comma-separated numbers in A") from None
    data = synthesize(values, position=args.position, design=_design(args.design), currents=currents,
                      noise_mm=args.noise_mm, placement_mm=args.placement_mm, seed=args.seed,
                      mesh_size=args.mesh_size or DATA_MESH)
    path = data.save(args.out)
    return {"file": str(path), "markers": len(data.marker_ids), "levels": len(data.currents)}


def _import(args) -> dict:
    from models.measurement import from_csv

    data = from_csv(args.csv, args.position, _design(args.design), args.noise_mm)
    return {"file": str(data.save(args.out)), "markers": len(data.marker_ids), "levels": len(data.currents)}


def _model(args):
    from models.docking_calibration import DockingMarkerModel, ModelConfig
    from models.measurement import load

    config = ModelConfig.from_toml(args.config) if args.config else ModelConfig()
    return DockingMarkerModel(load(args.data), config)


def _compare(args) -> dict:
    import numpy as np

    from models.calibration import error_summary
    from models.calibration_figures import plot_compare
    from puzzlebot.io import write_json_atomic

    model = _model(args)
    pred = model.fields({})
    data = model.data
    result = error_summary(model.observations, pred.ravel())
    err = data.displacement - pred
    result["markers"] = [{"id": mid, "current_a": c, "measured_mm": data.displacement[k, i].tolist(),
                          "predicted_mm": pred[k, i].tolist(), "error_mm": err[k, i].tolist(),
                          "error_norm_mm": float(np.hypot(*err[k, i]))}
                         for k, c in enumerate(data.currents) for i, mid in enumerate(data.marker_ids)]
    result["effects_on"] = model.config.effects
    result["model_error_mm"] = model.model_error
    files = [plot_compare(model, {}, args.out / "compare.png")]
    files.append(write_json_atomic(args.out / "compare.json", result))
    result["files"] = [str(f) for f in files]
    return result


def _diagnose(args) -> dict:
    from models.calibration import Calibration
    from puzzlebot.io import write_json_atomic

    model = _model(args)
    result = Calibration(model).diagnose()
    result["model_error_mm"] = model.model_error
    result["files"] = [str(write_json_atomic(args.out / "diagnose.json", result))]
    return result


def _ladder(args) -> dict:
    from models.calibration import Calibration
    from models.calibration_figures import plot_ladder
    from models.effects import BY_NAME
    from puzzlebot.io import write_json_atomic

    order = None
    if args.order:
        order = [n.strip() for n in args.order.split(",")]
        unknown = [n for n in order if n not in BY_NAME]
        if unknown:
            raise ValueError(f"--order: effect {unknown[0]!r} is unknown; valid: {', '.join(BY_NAME)}")
    model = _model(args)
    result = Calibration(model).ladder(order)
    files = [plot_ladder(result, args.out / "ladder.png")]
    files.append(write_json_atomic(args.out / "ladder.json", result))
    result["files"] = [str(f) for f in files]
    return result
