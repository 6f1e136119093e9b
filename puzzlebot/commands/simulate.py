"""`puzzlebot simulate`: one docking position of one design, solved; Eq. 4, Eq. 6, the Fig. 7 picture and VTU."""

from __future__ import annotations

import argparse
import logging

HELP = "simulate the docking mechanism of a design at a position (objective, clearance, PNG, VTU)"


# The `DockingParams` fields that `simulate` and `optimize` both take from the command line, each None
# (the model's default) unless given; and --wire-offsets, `MechanismParams.wire_offsets`.
MODEL_OPTIONS = ("mesh_size", "corner_size", "steps", "friction", "slip_length")


def add_model_arguments(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """--mesh-size, --corner-size, --steps, --friction, --slip-length (`MODEL_OPTIONS`) and --wire-offsets;
    `prefix` starts each help text."""
    p.add_argument("--mesh-size", type=float, default=None,
                   help=prefix + "element size, mm (default: the model's, 0.8)")
    p.add_argument("--corner-size", type=float, default=None,
                   help=prefix + "grade the mesh towards the re-entrant corners and the wires' patch ends, where the "
                        "stress is singular: the element size there as a fraction of --mesh-size, in (0, 1] (default: "
                        "a uniform mesh; 0.25, the check of the default's convergence, gives 2.8 times the DOFs and "
                        "costs about 7 times as much)")
    p.add_argument("--steps", type=int, default=None,
                   help=prefix + "load steps of the ramp (default: the model's, 10). With friction they are part of "
                        "the resolution: refine them with the mesh in a convergence check (docs/docking.md)")
    p.add_argument("--friction", type=float, default=None,
                   help=prefix + "self-contact friction coefficient (default: the model's, 1.0, the paper's)")
    p.add_argument("--slip-length", type=float, default=None, metavar="MM",
                   help=prefix + "the friction's stick, mm, as Abaqus' elastic slip (default: the model's, 0.0005). "
                        "0.004 took 30 %% fewer Newton iterations on the upper position (docs/docking.md)")
    p.add_argument("--wire-offsets", default=None, metavar="L,R:L,R",
                   help=prefix + "shift each wire's left and right anchor along the tab's side, mm (+ up), lower "
                        "wire first: a wire out of its channel on one side, e.g. 0,0:0.3,0 (default: level wires)")


def model_options(args: argparse.Namespace) -> dict:
    """The `MODEL_OPTIONS` given on the command line, by `DockingParams` field name, and 'wire_offsets'
    (pairs of floats) if --wire-offsets is given: plain values, for a run log's header."""
    given = {name: getattr(args, name) for name in MODEL_OPTIONS if getattr(args, name) is not None}
    if args.wire_offsets is not None:
        given["wire_offsets"] = parse_wire_offsets(args.wire_offsets)
    return given


def with_model_options(params, given: dict):
    """`params` (`DockingParams`) with the `model_options` in `given`; the wire offsets go to its mechanism."""
    from dataclasses import replace

    fields = {name: value for name, value in given.items() if name != "wire_offsets"}
    if "wire_offsets" in given:
        fields["mechanism"] = replace(params.mechanism, wire_offsets=given["wire_offsets"])
    return replace(params, **fields)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from puzzlebot.cli import add_output_arguments

    p.add_argument("--position", default="upper", help="docking position: upper or lower (default upper)")
    p.add_argument("--design", default="5,5,5:5,5,5,5,5",
                   help="row heights and column widths, mm, 'h1,h2,h3:w1,...,w5' (default uniform)")
    p.add_argument("--current", type=float, default=0.5, help="SMA supply current, A (default 0.5)")
    add_model_arguments(p)
    p.add_argument("--thickness", type=float, default=None, help="out-of-plane thickness, mm (default: the model's)")
    p.add_argument("--contact", choices=("mid-nodes", "chords"), default="mid-nodes",
                   help="self-contact on the polyline through every boundary node (default) or on the chords "
                        "between element corners, which bent beams cross by up to a third of their thickness "
                        "(the model before 2026-12-18; docs/docking.md)")
    p.add_argument("--load", choices=("sma", "distributed"), default="sma",
                   help="SMA wires (default) or the same force spread along the tab's sides")
    p.add_argument("--mesh-spread", action="store_true",
                   help="also solve at 0.975 and 1.025 x the element size and report the objective's relative "
                        "spread, and the largest mean move of the six markers from the nominal mesh's, mm: how much of "
                        "it the mesh decides (large where the lattice snapped through)")
    p.add_argument("--current-spread", action="store_true",
                   help="also solve at 1 -/+ 1e-6 x the current and report the objective's relative spread: "
                        "and the largest mean move of the six markers, mm: how much of it the solver's path decides "
                        "(large where the lattice snapped through)")
    p.add_argument("--wire-spread", action="store_true",
                   help="also solve with each anchor of each wire moved -/+ 0.3 mm along the tab's side, one at a "
                        "time, and report the objective's relative spread, the markers' largest mean move, mm, and "
                        "the states: how much of it the wires' placement decides (a wire out of its channel turned "
                        "the paper's upper top edge the other way)")
    p.add_argument("--samples", type=int, default=1,
                   help="also solve at SAMPLES - 1 currents drawn within +-0.1 %% of --current and report the "
                        "objective's mean and standard error (where the lattice snapped through, the number that "
                        "comes closest to converging with the mesh) and the states the samples reached, told "
                        "apart by their markers (default 1: the nominal current only)")
    add_output_arguments(p, default_out="runs/simulate")


def parse_wire_offsets(text: str) -> tuple[tuple[float, float], ...]:
    """'L,R:L,R' (mm, one pair per wire) as `MechanismParams.wire_offsets`."""
    from models.errors import ParameterError

    try:
        pairs = tuple(tuple(float(v) for v in pair.split(",")) for pair in text.split(":"))
    except ValueError:
        pairs = ()
    if not pairs or any(len(pair) != 2 for pair in pairs):
        raise ParameterError("--wire-offsets", text, "'L,R:L,R', a left and a right offset in mm per wire")
    return pairs


def params_from_args(args: argparse.Namespace):
    from models.docking import DockingParams

    given = model_options(args)
    if args.thickness is not None:
        given["thickness"] = args.thickness
    return with_model_options(DockingParams(current=args.current, load=args.load,
                                            contact_mid_nodes=args.contact == "mid-nodes"), given)


def run(args: argparse.Namespace) -> dict:
    from fem.io import write_vtu
    from models.docking import (check_samples, current_spread, mesh_spread, model_record, sampled, simulate, summary,
                                wire_spread)
    from models.figures import plot_mechanism
    from models.lattice import Design
    from puzzlebot.io import software_record, write_json_atomic

    design, params = Design.parse(args.design), params_from_args(args)
    check_samples(args.samples)  # a bad count fails before any solve
    sim = simulate(design, args.position, params)
    out = args.out
    result = summary(sim) | {"model": model_record(params), "software": software_record()}
    # each spread: the flag, its name (the JSON keys' prefix), the function, and its axis' key there and here
    for flag, name, spread_of, axis, label in (
            (args.mesh_spread, "mesh_spread", mesh_spread, "mesh_sizes_mm", "sizes_mm"),
            (args.current_spread, "current_spread", current_spread, "currents_a", "currents_a"),
            (args.wire_spread, "wire_spread", wire_spread, "wire_offsets_mm", "offsets_mm")):
        if flag:
            spread = spread_of(design, args.position, params, solved=sim)
            result.update({name: spread["relative_spread"], f"{name}_{label}": spread[axis],
                           f"{name}_objectives": spread["objectives"], f"{name}_marker_mm": spread["marker_spread_mm"],
                           f"{name}_states": spread["states"]})
    if args.samples > 1:
        mean = sampled(design, args.position, params, args.samples, solved=sim)
        result.update({"sampled_objective": mean["objective"], "sampled_objective_sem": mean["objective_sem"],
                       "sampled_objectives": mean["objective_samples"], "sampled_currents_a": mean["currents_a"],
                       "sampled_marker_spread_mm": mean.get("marker_spread_mm"), "sampled_states": mean.get("states")})
    files = [plot_mechanism(sim, out / f"mechanism_{args.position}.png"),
             write_vtu(out / f"mechanism_{args.position}.vtu", sim.mesh, sim.result.displacement)]
    result["files"] = [str(f) for f in files]
    files.append(write_json_atomic(out / f"simulate_{args.position}.json", result))
    result["files"] = [str(f) for f in files]
    if not result["converged"]:  # the files hold what was reached; a script must still tell it from a result
        logging.getLogger("puzzlebot").error("the solve did not reach the full current: %s", result["status"])
        result["_exit_code"] = 1
    return result
