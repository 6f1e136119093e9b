"""`puzzlebot calibrate ACTION`: a model against measurements, the docking markers or the gait's slip.

Actions: `effects` (a registry), `synthesize` (a measurement file made with hidden effects),
`import` (a CSV table to the JSON format), `compare` (errors and the figure: Fig. 5(b) for markers,
slip against cycle for the gait), `diagnose` (which effect explains the residual), `ladder` (the error
after each effect added). `--kind slip` selects the gait where a file does not say; `compare`,
`diagnose` and `ladder` read the kind from the file's `format`.
"""

from __future__ import annotations

import argparse

HELP = "compare the docking model with marker measurements (or the gait with slip), diagnose the missing effect"
KINDS = ("docking", "slip")


def _data_args(p) -> None:
    from puzzlebot.cli import input_file

    p.add_argument("--data", required=True, type=input_file("--data"),
                   help="measurement file (JSON, format puzzlebot-measurement v1 for markers or puzzlebot-slip v1 "
                        "for gait slip)")
    p.add_argument("--config", default=None, type=input_file("--config"),
                   help="model configuration (TOML: [model], [effects.NAME])")


def _kind_arg(p) -> None:
    p.add_argument("--kind", choices=KINDS, default="docking",
                   help="docking: markers of the docking FEM (default); slip: slip of the MuJoCo gait")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments, input_file, output_file

    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    p = sub.add_parser("effects", help="list the registry of effects")
    _kind_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else there")
    p.set_defaults(_action=_effects)

    p = sub.add_parser("synthesize", help="write a measurement made by the model with hidden effects")
    _kind_arg(p)
    p.add_argument("--effect", action="append", default=[], metavar="NAME=VALUE",
                   help="an effect to hide (NAME=VALUE or NAME.PARAM=VALUE); repeat for more")
    p.add_argument("--noise-mm", type=float, default=0.02, help="marker reading noise, one sigma, mm (default 0.02)")
    p.add_argument("--placement-mm", type=float, default=0.05, help="marker placement error, one sigma, mm")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--position", default="upper", choices=("upper", "lower"))
    p.add_argument("--design", default="5,5,5:5,5,5,5,5", help="'h1,h2,h3:w1,...,w5', mm")
    p.add_argument("--currents", default="0.2,0.3", help="current levels, A, comma-separated (default 0.2,0.3)")
    p.add_argument("--mesh-size", type=float, default=None, help="element size of the data's mesh, mm (default 0.8)")
    p.add_argument("--element-order", type=int, default=None, choices=(1, 2),
                   help="element order of the data's mesh (default 2, quadratic)")
    _gait_args(p)
    p.add_argument("--cycles", type=int, default=4, help="slip: gait cycles, one reading after each (default 4)")
    p.add_argument("--out", required=True, type=output_file, help="measurement file to write")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else there")
    p.set_defaults(_action=_synthesize)

    p = sub.add_parser("import", help="convert a CSV marker table (or a gait_<scenario>.csv) to the JSON format")
    _kind_arg(p)
    p.add_argument("--csv", required=True, type=input_file("--csv"))
    p.add_argument("--position", default=None, choices=("upper", "lower"), help="docking: required")
    p.add_argument("--design", default=None, help="docking: required, 'h1,h2,h3:w1,...,w5', mm")
    p.add_argument("--noise-mm", type=float, default=None, help="default sigma, mm, for rows without one "
                                                                "(slip: required)")
    _gait_args(p, scenario_default=None)
    p.add_argument("--out", required=True, type=output_file, help="measurement file to write")
    p.add_argument("--json", action="store_true")
    p.set_defaults(_action=_import)

    for name, fn, text in (("compare", _compare, "errors of the model at every marker, and the figure"),
                           ("diagnose", _diagnose, "which effect explains the residual"),
                           ("ladder", _ladder, "the error after each effect added in turn")):
        p = sub.add_parser(name, help=text)
        _data_args(p)
        if name in ("diagnose", "ladder"):
            p.add_argument("--workers", type=int, default=None,
                           help="processes for the independent model evaluations (default: the CPUs)")
        if name == "ladder":
            p.add_argument("--order", default=None, help="effects to add in this order (comma-separated); "
                                                          "default: the best next effect each time")
        add_output_arguments(p, default_out=f"runs/calibrate-{name}")
        p.set_defaults(_action=fn)


def _gait_args(p, scenario_default="collective") -> None:
    p.add_argument("--scenario", choices=("collective", "single"), default=scenario_default,
                   help="slip: the gait scenario" + (" (default: from the file name gait_<scenario>.csv)"
                                                     if scenario_default is None else f" (default {scenario_default})"))
    p.add_argument("--period", type=float, default=4.0, help="slip: commanded seconds per gait cycle (default 4)")
    p.add_argument("--current", type=float, default=None, help="slip: limb SMA current, A (default: the model's)")


def run(args: argparse.Namespace) -> dict:
    return args._action(args)


def _registry(kind: str):
    from models.effects import GAIT_REGISTRY, REGISTRY

    return GAIT_REGISTRY if kind == "slip" else REGISTRY


def _effects(args) -> dict:
    from models.effects import describe

    return {"effects": describe(_registry(args.kind))}


def _design(text):
    from models.lattice import Design

    return Design.parse(text).vector.tolist()


def _synthesize(args) -> dict:
    from models.effects import parse_assignment

    values = {}
    for e in args.effect:
        values.update(parse_assignment(e, _registry(args.kind)))
    if args.kind == "slip":
        from sim_env.slip_calibration import synthesize_slip

        if args.cycles < 1:
            raise ValueError(f"--cycles = {args.cycles} is invalid; valid range: [1, inf)")
        data = synthesize_slip(values, scenario=args.scenario, cycles=args.cycles, noise_mm=args.noise_mm,
                               seed=args.seed, period=args.period, current=args.current)
        return {"file": str(data.save(args.out)), "positions": len(data.positions), "cycles": len(data.cycles)}
    from models.docking_calibration import DATA_MESH, MODEL_ORDER, synthesize

    try:
        currents = tuple(float(c) for c in args.currents.split(","))
    except ValueError:
        raise ValueError(f"--currents = {args.currents!r} is invalid; valid: comma-separated numbers in A") from None
    data = synthesize(values, position=args.position, design=_design(args.design), currents=currents,
                      noise_mm=args.noise_mm, placement_mm=args.placement_mm, seed=args.seed,
                      mesh_size=args.mesh_size or DATA_MESH, order=getattr(args, "element_order", None) or MODEL_ORDER)
    path = data.save(args.out)
    return {"file": str(path), "markers": len(data.marker_ids), "levels": len(data.currents)}


def _import(args) -> dict:
    if args.kind == "slip":
        from models.slip_measurement import from_gait_csv

        if args.noise_mm is None:
            raise ValueError("--noise-mm is required with --kind slip: a gait table holds no uncertainty")
        current = args.current
        if current is None:
            from sim_env.gait import params_from

            current = params_from({}).wires.current
        data = from_gait_csv(args.csv, args.period, current, args.noise_mm, args.scenario)
        return {"file": str(data.save(args.out)), "positions": len(data.positions), "cycles": len(data.cycles)}
    from models.measurement import from_csv

    for name in ("position", "design"):
        if getattr(args, name) is None:
            raise ValueError(f"--{name} is required with --kind docking: a marker table does not hold it")
    data = from_csv(args.csv, args.position, _design(args.design), args.noise_mm)
    return {"file": str(data.save(args.out)), "markers": len(data.marker_ids), "levels": len(data.currents)}


def _file_kind(path) -> str:
    """'slip' or 'docking', from the file's `format` field."""
    from models import measurement, slip_measurement
    from models.measurement import MeasurementError

    obj = measurement.read_json(path)
    fmt = obj.get("format") if isinstance(obj, dict) else None
    kinds = {measurement.FORMAT: "docking", slip_measurement.FORMAT: "slip"}
    if fmt not in kinds:
        raise MeasurementError("format", f"{fmt!r}; expected {measurement.FORMAT!r} (markers) or "
                                         f"{slip_measurement.FORMAT!r} (gait slip)")
    return kinds[fmt]


def _model(args):
    if _file_kind(args.data) == "slip":
        from models.slip_measurement import load
        from sim_env.slip_calibration import GaitSlipModel, SlipConfig

        return GaitSlipModel(load(args.data), SlipConfig.from_toml(args.config) if args.config else SlipConfig())
    from models.docking_calibration import DockingMarkerModel, ModelConfig
    from models.measurement import load

    config = ModelConfig.from_toml(args.config) if args.config else ModelConfig()
    return DockingMarkerModel(load(args.data), config)


def _model_error(model) -> float:
    """The model's own one-sigma error, mm (RMS over the values where it varies)."""
    import numpy as np

    return float(np.sqrt(np.mean(np.square(model.model_error))))


def _compare(args) -> dict:
    import numpy as np

    from models.calibration import error_summary
    from models.calibration_figures import plot_compare

    model = _model(args)
    if _file_kind(args.data) == "slip":
        return _compare_slip(model, args)
    pred = model.fields({})
    data = model.data
    result = error_summary(model.observations, model.predict({}))
    err = data.displacement - pred
    bar = data.scale_bar
    if bar is not None:  # what the bar says of the camera: its length and direction as read at rest
        v = np.diff(bar.reference, axis=0)[0]
        result["scale_bar"] = {"length_mm": bar.length, "length_read_mm": float(np.hypot(*v)),
                               "angle_deg": bar.angle_deg, "angle_read_deg": float(np.degrees(np.arctan2(v[1], v[0]))),
                               "moved_mm": (bar.measured - bar.reference).mean(axis=(0, 1)).tolist()}
    result["markers"] = [{"id": mid, "current_a": c, "measured_mm": data.displacement[k, i].tolist(),
                          "predicted_mm": pred[k, i].tolist(), "error_mm": err[k, i].tolist(),
                          "error_norm_mm": float(np.hypot(*err[k, i]))}
                         for k, c in enumerate(data.currents) for i, mid in enumerate(data.marker_ids)]
    return _write_compare(model, result, plot_compare, args)


def _compare_slip(model, args) -> dict:
    import numpy as np

    from models.calibration import error_summary
    from models.calibration_figures import plot_slip

    pred = model.fields({})
    data = model.data
    result = error_summary(model.observations, pred.ravel())
    err = np.abs(data.slip - pred)
    own = model.model_error.reshape(pred.shape)
    result["cycles"] = list(data.cycles)
    result["positions"] = [{"name": n, "mean_error_mm": float(err[:, j].mean()),
                            "rms_error_mm": float(np.sqrt(np.mean(err[:, j] ** 2))),
                            "max_error_mm": float(err[:, j].max()), "measured_mm": data.slip[:, j].tolist(),
                            "predicted_mm": pred[:, j].tolist(),
                            "model_error_mm": float(np.sqrt(np.mean(own[:, j] ** 2)))}
                           for j, n in enumerate(data.positions)]
    return _write_compare(model, result, plot_slip, args)


def _write_compare(model, result: dict, plot, args) -> dict:
    from puzzlebot.io import write_json_atomic

    result["effects_on"] = model.config.effects
    result["model_error_mm"] = _model_error(model)
    files = [plot(model, {}, args.out / "compare.png")]
    files.append(write_json_atomic(args.out / "compare.json", result))
    result["files"] = [str(f) for f in files]
    return result


def _diagnose(args) -> dict:
    from models.calibration import Calibration
    from puzzlebot.io import write_json_atomic

    model = _model(args)
    result = Calibration(model, workers=args.workers).diagnose()
    result["model_error_mm"] = _model_error(model)
    result["files"] = [str(write_json_atomic(args.out / "diagnose.json", result))]
    return result


def _ladder(args) -> dict:
    from models.calibration import Calibration
    from models.calibration_figures import plot_ladder
    from puzzlebot.io import write_json_atomic

    model = _model(args)
    order = None
    if args.order:
        order = [n.strip() for n in args.order.split(",")]
        names = [e.name for e in model.effects]
        unknown = [n for n in order if n not in names]
        if unknown:
            raise ValueError(f"--order: effect {unknown[0]!r} is unknown; valid: {', '.join(names)}")
    result = Calibration(model, workers=args.workers).ladder(order)
    files = [plot_ladder(result, args.out / "ladder.png")]
    files.append(write_json_atomic(args.out / "ladder.json", result))
    result["files"] = [str(f) for f in files]
    return result
