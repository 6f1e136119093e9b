"""`puzzlebot bench fem`: speed and accuracy of the 2D hyperelastic solver on its reference problems.

Cases (all Warp CPU kernels, float64, warm: the kernel module is loaded before timing):
- block-5k: a Dragon Skin 10 block with a hole (about 5k DOF), incompressible
  Neo-Hookean plane stress, stretched 50 % and sheared in a 5-step ramp; the
  same solve in scikit-fem on the same mesh, to the same tolerance, gives
  `skfem_ratio` (its time over ours) and the field agreement;
- block-5k-splu: the same with scipy `splu` (symmetric mode) instead of qdldl;
- cook: Cook's membrane in the linear-elastic limit, error against 23.96;
- cantilever: the large-deflection cantilever (L/t = 20) to alpha = 5, errors
  against the elastica at alpha = 1 and 5;
- max_step_300mm: the collision-free step of a 300 mm random step on the lower
  docking mesh at rest, checked in pieces (`BarrierContact.sweep`) and in one
  piece, with the ratio of their times;
- docking_*: one docking evaluation (issue 4), at the default and other settings.
Warp's first-use compile of the kernels is measured apart, in a subprocess
with an empty kernel cache.

Repeats: block-5k, block-5k-splu and the scikit-fem peer take turns (one untimed round, then
`--repeats` rounds; the peer joins the first `--skfem-repeats` of them), so that their ratios come
from the same minutes; cook and the contact lattice `--repeats` after one warm-up; the cantilever and
the docking cases `--repeats // 2` (at least 1) after one warm-up; max_step_300mm in turns,
`--repeats // 2` rounds, the cheap "pieces" side warmed up once and the 5 s "whole" side not;
docking_upper_graded once, no warm-up. Every case records its `repeats`, `warmup` and `times`.
`--cases` (or `--no-docking`) runs a subset: `--cases block-5k,cook` takes seconds.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HELP = "FEM solver: warm solve times, Newton iterations, linear-solve share, scikit-fem ratio, accuracy"
EXTRA_PACKAGES = ("scikit-fem",)
REPEATS_HELP = ("timed runs of block-5k (and its splu and scikit-fem peers, in turns), cook and the contact lattice, "
                "after one untimed; the cantilever, max_step_300mm and docking cases take half (at least 1); "
                "docking_upper_graded one, no warm-up; every case records its repeats, warm-up and times")

log = logging.getLogger("puzzlebot")

DEFAULT_SIZE = 0.2
DOCKING_CASES = ("docking_upper", "docking_upper_frictionless", "docking_upper_slip_0.004",
                 "docking_upper_linear_0.4", "docking_upper_graded")
CASES = ("block-5k", "block-5k-splu", "skfem", "cook", "cantilever", "lattice-3k-contact", "max_step_300mm",
         *DOCKING_CASES)
"""The names `--cases` takes (block-5k: the block at `--size`; skfem: the scikit-fem peer of block-5k)."""
SKFEM_MISSING = "skfem peer skipped: scikit-fem not installed (pip install puzzlebot[test])"


def _case_list(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in CASES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"{unknown[0] if unknown else text!r} is not a case; valid: "
                                         f"comma-separated names among {', '.join(CASES)}")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from puzzlebot.commands.bench import int_at_least, positive_float

    parser.add_argument("--size", type=positive_float(), default=DEFAULT_SIZE,
                        help="element size of block-5k, mm (0.2: about 5k DOF; another size names the case "
                             "by its DOFs and drops its time target)")
    parser.add_argument("--skfem-repeats", type=int_at_least(1), default=2,
                        help="rounds of the block's turns that the scikit-fem peer joins (median; default 2)")
    parser.add_argument("--no-cold-compile", action="store_true",
                        help="skip timing Warp's compile of the kernels with an empty cache in a subprocess "
                             "(a few seconds)")
    parser.add_argument("--cases", type=_case_list, default=None,
                        help=f"comma-separated cases to run (default: all): {', '.join(CASES)}")
    parser.add_argument("--no-docking", action="store_true", help="leave out the docking_* cases (minutes)")


def _block(size):
    from shapely.geometry import Point, box

    from fem import Displacement, Fixed, mesh_polygon

    mesh = mesh_polygon(box(0, 0, 10, 6).difference(Point(5, 3).buffer(1.5)), size=size)
    bottom = mesh.nodes_where(lambda x, y: np.isclose(y, 0))
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 6))
    shift = (1.0, 3.0)
    return mesh, bottom, top, shift, [Fixed(bottom), Displacement(top, shift)]


def _with_cpu(fn, cpu: list):
    """`fn`, appending each call's CPU seconds of this process to `cpu` (on the shared machine, wall time
    includes waiting for a core)."""
    def timed():
        c0 = time.process_time()
        r = fn()
        cpu.append(time.process_time() - c0)
        return r
    return timed


def _record(name, times, res, cpu, dofs, warmup) -> dict:
    """A solve case's entry: the median of `times`, the CPU seconds of the timed calls, what the last solve did."""
    return {"name": name, "seconds": statistics.median(times), "repeats": len(times), "warmup": warmup,
            "times": times, "cpu_seconds": float(np.median(cpu[warmup:])),
            "newton_iterations": res.newton_iterations,
            "linear_solve_share": res.stats["linear_solve_seconds"] / times[-1],
            "assembly_share": res.stats["assembly_seconds"] / times[-1],
            "dofs": dofs, "converged": res.converged, "linear_solver": res.stats["linear_solver"]}


def _case(name, fn, repeats, dofs, extra=None, warmup=1):
    from puzzlebot.timing import median_seconds

    cpu = []
    _, times, res = median_seconds(_with_cpu(fn, cpu), repeats, warmup=warmup)
    out = _record(name, times, res, cpu, dofs, warmup)
    out.update(extra(res) if extra else {})
    return out, res


def _cold_compile_seconds() -> tuple[float | None, str | None]:
    """Seconds of Warp's compile of `fem.kernels` with an empty kernel cache, in a subprocess; and None with
    the reason (the subprocess' exit code and its last stderr lines) when it failed. The cache directory is
    removed afterwards."""
    cache = tempfile.mkdtemp(prefix="warp-cold-")
    try:
        code = ("import time, warp as wp\n"
                f"wp.config.kernel_cache_dir = {cache!r}\n"
                "import fem.kernels as k\n"
                "t = time.perf_counter(); wp.load_module(k, device='cpu'); print(time.perf_counter() - t)\n")
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    try:
        if out.returncode != 0:
            raise ValueError
        return float(out.stdout.strip().splitlines()[-1]), None
    except (IndexError, ValueError):
        tail = " | ".join(out.stderr.strip().splitlines()[-3:])
        why = f"cold compile failed (exit {out.returncode}): {tail or out.stdout.strip()[-200:]}"
        log.warning("bench fem: %s", why)
        return None, why


def _contact_lattice_case(repeats: int) -> dict:
    """A 4 x 3 mm block with slots that close under 0.9 mm of compression: IPC self-contact in the solve."""
    import shapely
    from shapely.geometry import Point, box

    import fem._contact_kernels
    import warp as wp
    from fem import Displacement, ElasticModel, Fixed, NeoHookean, SolverOptions, mesh_polygon, solve
    from fem.contact import BarrierContact, barrier_stiffness

    wp.load_module(fem._contact_kernels, device="cpu")
    slots = [box(x0, y0, x0 + 1.3, y0 + 0.25) for y0 in (0.9, 1.85) for x0 in (0.5, 2.2)]
    hole = Point(2.0, 1.42).buffer(0.2, quad_segs=3)
    mesh = mesh_polygon(box(0.0, 0.0, 4.0, 3.0).difference(shapely.union_all(slots + [hole])), 0.12)
    bottom = mesh.nodes_where(lambda x, y: y < 1e-9)
    top = mesh.nodes_where(lambda x, y: y > 3.0 - 1e-9)
    mat = NeoHookean()
    loads = [Fixed(bottom), Displacement(top, (0.0, -0.9))]

    def solve_once():
        contact = BarrierContact.from_mesh(mesh, dhat=0.05, kappa=barrier_stiffness(mat.mu, 0.05, scale=0.1))
        res = solve(ElasticModel(mesh, mat), loads, [contact], SolverOptions(steps=6, max_iterations=80))
        res.stats["intersections"] = contact.has_intersections(res.positions)
        return res

    case, _ = _case("lattice-3k-contact", solve_once, repeats, 2 * mesh.n_nodes,
                    lambda r: {"intersection_free": not r.stats["intersections"]})
    return case


def _long_step_case(repeats: int, length: float = 300.0) -> dict:
    """BarrierContact.max_step of a step `length` mm long (Gaussian per node, its largest component
    scaled to `length`) on the lower docking mesh at rest, in pieces and in one piece, timed in turns."""
    from fem.contact import BarrierContact
    from models.docking import DockingParams, contact_potentials, mesh_mechanism
    from models.lattice import Design
    from models.mechanism import build_mechanism
    from puzzlebot.timing import interleaved_medians

    params = DockingParams()
    mech = build_mechanism(Design.uniform(), "lower", params.mechanism)
    mesh = mesh_mechanism(mech, params.mesh_size, params.element_order, params.corner_size, params.corner_growth)
    pieces, = contact_potentials(mesh, params)
    whole = BarrierContact.from_mesh(mesh, dhat=pieces.dhat, kappa=pieces.kappa, mid_nodes=params.contact_mid_nodes,
                                     sweep=np.inf)
    dx = np.random.default_rng(0).normal(size=mesh.points.shape)
    dx *= length / np.abs(dx).max()
    fractions = {}

    def query(name, contact):
        # The fraction is kept from the timed calls: one more call in one piece would cost seconds.
        return lambda: fractions.__setitem__(name, contact.max_step(mesh.points, dx))

    # One call in one piece costs about 5 s: only the cheap side is warmed up (untimed), then both in turns.
    query("pieces", pieces)()
    rounds = max(1, repeats // 2)
    medians = interleaved_medians({"pieces": query("pieces", pieces), "whole": query("whole", whole)},
                                  rounds, warmup=0)
    return {"name": "max_step_300mm", "seconds": medians["pieces"], "one_piece_seconds": medians["whole"],
            "repeats": rounds, "warmup": {"pieces": 1, "whole": 0},
            "one_piece_over_pieces": medians["whole"] / medians["pieces"], "sweep_mm": pieces.sweep,
            "step_mm": length, "fraction": fractions["pieces"], "one_piece_fraction": fractions["whole"],
            "dofs": 2 * mesh.n_nodes}


def _docking_case(name: str, position: str, repeats: int, warmup: int = 1, **changes) -> dict:
    """One docking evaluation at the model's default resolution (issue 4's target: under 0.5 s warm),
    or with `changes` to its DockingParams."""
    from dataclasses import replace

    from models.docking import DockingParams, simulate
    from models.lattice import Design
    from puzzlebot.timing import median_seconds

    params = replace(DockingParams(), **changes)
    seconds, times, sim = median_seconds(lambda: simulate(Design.uniform(), position, params), repeats,
                                         warmup=warmup)
    r = sim.result
    return {"name": name, "seconds": seconds, "repeats": repeats, "warmup": warmup, "times": times,
            "newton_iterations": r.newton_iterations,
            "linear_solve_share": r.stats["linear_solve_seconds"] / times[-1],
            "assembly_share": r.stats["assembly_seconds"] / times[-1], "dofs": 2 * sim.mesh.n_nodes,
            "converged": r.converged, "objective": sim.objective, "mesh_size": params.mesh_size,
            "corner_size": params.corner_size,
            "element_order": params.element_order, "stabilized_steps": r.stats["stabilized_steps"],
            "unsettled_lags": r.stats["unsettled_lags"]}


def _selected(args) -> list[str]:
    names = list(args.cases) if args.cases else list(CASES)
    if args.no_docking:
        names = [n for n in names if n not in DOCKING_CASES]
    return names


def run(args: argparse.Namespace) -> dict:
    import warp as wp

    import fem.kernels
    from fem import EdgeTraction, ElasticModel, Fixed, NeoHookean, SolverOptions, map_mesh, rectangle_mesh, solve
    from puzzlebot.timing import in_turns

    logging.getLogger("skfem").setLevel(logging.WARNING)  # an INFO line per assembly would drown the log
    selected = _selected(args)
    notes = []
    skfem_version = None
    if "skfem" in selected:
        try:
            import skfem

            from puzzlebot.benchmarks.skfem_peer import solve_neo_hookean
            skfem_version = getattr(skfem, "__version__", None)
        except ImportError:
            log.warning("bench fem: %s; skfem_ratio is null", SKFEM_MISSING)
            notes.append(SKFEM_MISSING)
            selected.remove("skfem")

    t0 = time.perf_counter()
    wp.load_module(fem.kernels, device="cpu")
    warp_load = time.perf_counter() - t0
    cases = []
    block = splu = skfem = upper = slip = None

    # block-5k, with both linear solvers, and the scikit-fem peer: in turns
    block_name = "block-5k"
    if {"block-5k", "block-5k-splu", "skfem"} & set(selected):
        mesh, bottom, top, shift, loads = _block(args.size)
        dofs = 2 * mesh.n_nodes
        if args.size != DEFAULT_SIZE:
            block_name = f"block-{dofs / 1000:.3g}k"  # by its DOFs: it is not the 5k block
        model = ElasticModel(mesh, NeoHookean(), 2.0)
        cpu = {"block-5k": [], "block-5k-splu": []}
        turns = {}
        # The peers need our displacement: block-5k runs whenever one of them does.
        turns["block-5k"] = (_with_cpu(lambda: solve(model, loads, options=SolverOptions(steps=5, rtol=1e-9)),
                                       cpu["block-5k"]), args.repeats)
        if "block-5k-splu" in selected:
            splu_options = SolverOptions(steps=5, rtol=1e-9, linear_solver="splu")
            turns["block-5k-splu"] = (_with_cpu(lambda: solve(model, loads, options=splu_options),
                                                cpu["block-5k-splu"]), args.repeats)
        if "skfem" in selected:
            fixed = np.concatenate([2 * bottom, 2 * bottom + 1, 2 * top, 2 * top + 1])
            value = np.concatenate([np.zeros(2 * len(bottom)), np.full(len(top), shift[0]),
                                    np.full(len(top), shift[1])])
            turns["skfem"] = (lambda: solve_neo_hookean(mesh.points, mesh.triangles, NeoHookean().c10, 2.0, fixed,
                                                        value, steps=5, rtol=1e-9), args.skfem_repeats)
        timed = in_turns(turns)
        block = _record(block_name, *timed["block-5k"], cpu["block-5k"], dofs, warmup=1)
        cases.append(block)
        if "block-5k-splu" in timed:
            splu = _record(f"{block_name}-splu", *timed["block-5k-splu"], cpu["block-5k-splu"], dofs, warmup=1)
            cases.append(splu)
        if "skfem" in timed:
            times, (u_sk, sk_iters) = timed["skfem"]
            res = timed["block-5k"][1]
            skfem = {"seconds": statistics.median(times), "repeats": len(times), "warmup": 1, "times": times,
                     "newton_iterations": sk_iters, "version": skfem_version,
                     "field_difference": float(np.linalg.norm(res.displacement - u_sk) / np.linalg.norm(u_sk))}

    if "cook" in selected:
        # Cook's membrane, linear-elastic limit
        n = 32
        cook_mesh = map_mesh(rectangle_mesh(1, 1, n, n), [(0, 0), (48, 44), (48, 60), (0, 44)])
        left = cook_mesh.nodes_where(lambda x, y: np.isclose(x, 0))
        right = cook_mesh.nodes_where(lambda x, y: np.isclose(x, 48))
        point = cook_mesh.nodes_where(lambda x, y: np.isclose(x, 48) & np.isclose(y, 52))[0]
        scale = 1e-4
        cook_model = ElasticModel(cook_mesh, NeoHookean.from_lame(1.0, 1.0 / 3.0, plane="stress"), 1.0)
        cook_loads = [Fixed(left), EdgeTraction(right, (0.0, scale / 16.0))]
        cook, _ = _case("cook", lambda: solve(cook_model, cook_loads, options=SolverOptions(steps=1, rtol=1e-10)),
                        args.repeats, 2 * cook_mesh.n_nodes,
                        lambda r: {"displacement": r.displacement[point, 1] / scale,
                                   "error": r.displacement[point, 1] / scale / 23.96 - 1})
        cases.append(cook)

    if "cantilever" in selected:
        # Cantilever to alpha = 5
        length, depth = 40.0, 2.0
        c_mesh = rectangle_mesh(length, depth, 240, 12)
        mat = NeoHookean()
        ei = 6 * mat.c10 * depth**3 / 12
        c_left = c_mesh.nodes_where(lambda x, y: np.isclose(x, 0))
        c_right = c_mesh.nodes_where(lambda x, y: np.isclose(x, length))
        tip = c_right[np.argmin(np.abs(c_mesh.points[c_right, 1] - depth / 2))]
        c_model = ElasticModel(c_mesh, mat, 1.0)
        c_loads = [Fixed(c_left), EdgeTraction(c_right, (0.0, -5 * ei / length**2 / depth))]

        def elastica(r):
            d1 = -r.displacements[np.argmin(np.abs(r.times - 0.2))][tip, 1] / length
            d5 = -r.displacements[-1][tip, 1] / length
            return {"deflection_alpha1": d1, "error_alpha1": d1 / 0.30172 - 1,
                    "deflection_alpha5": d5, "error_alpha5": d5 / 0.71379 - 1}

        cant, _ = _case("cantilever", lambda: solve(c_model, c_loads, options=SolverOptions(steps=10)),
                        max(1, args.repeats // 2), 2 * c_mesh.n_nodes, elastica)
        cases.append(cant)

    if "lattice-3k-contact" in selected:
        cases.append(_contact_lattice_case(args.repeats))
    if "max_step_300mm" in selected:
        cases.append(_long_step_case(args.repeats))
    half = max(1, args.repeats // 2)
    if "docking_upper" in selected:
        upper = _docking_case("docking_upper", "upper", half)
        cases.append(upper)
    if "docking_upper_frictionless" in selected:
        # What the paper's self-contact friction (the default, mu = 1) costs.
        cases.append(_docking_case("docking_upper_frictionless", "upper", half, friction=0.0))
    if "docking_upper_slip_0.004" in selected:
        # The friction's stick 8 times the default, Abaqus' default elastic slip for a 0.8 mm face: a third
        # fewer Newton iterations, the objective 0.2 % off the default's (docs/docking.md).
        slip = _docking_case("docking_upper_slip_0.004", "upper", half, slip_length=0.004)
        cases.append(slip)
    if "docking_upper_linear_0.4" in selected:
        # The previous default, linear triangles at 0.4 mm: faster, but stiff in the beams' bending.
        cases.append(_docking_case("docking_upper_linear_0.4", "upper", half, element_order=1, mesh_size=0.4))
    if "docking_upper_graded" in selected:
        # The convergence check's mesh, graded to a quarter at the singular points (docs/docking.md): one solve,
        # no warm-up (about 7 times the default's; the cases before it have warmed the code up).
        cases.append(_docking_case("docking_upper_graded", "upper", 1, warmup=0, corner_size=0.25))

    compile_seconds, compile_error = (None, None) if args.no_cold_compile else _cold_compile_seconds()
    if compile_error:
        notes.append(compile_error)
    targets = {"skfem_ratio_min": 5.0}
    if args.size == DEFAULT_SIZE:
        targets["block-5k_seconds_max"] = 0.3
    return {
        "cases": cases,
        "cases_run": [c["name"] for c in cases],
        "skfem_ratio": None if skfem is None else skfem["seconds"] / block["seconds"],
        "skfem": skfem,
        "splu_over_qdldl": None if splu is None else splu["seconds"] / block["seconds"],
        "slip_0.004_speedup": None if upper is None or slip is None else upper["seconds"] / slip["seconds"],
        "ratios": "skfem_ratio and splu_over_qdldl: timed in turns with block-5k; slip_0.004_speedup: cases timed "
                  "one after the other (each solve takes 10-90 s)",
        "warp_load_seconds": warp_load,
        "warp_compile_seconds": compile_seconds,
        "targets": targets,
        "notes": notes,
    }
