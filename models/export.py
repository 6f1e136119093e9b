"""Module geometry as files: the JSON description, triangle meshes (STL/OBJ) and their builders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from trimesh.creation import extrude_polygon, triangulate_polygon

from models.errors import ParameterError, check_range
from models.topology import Module, Topology, planar_tab_misfit


def check_thickness(thickness: float, radius: float) -> float:
    """`thickness` (mm) if a spherical shell of it fits inside the sphere of `radius`, else ParameterError."""
    if not 0.0 < thickness < radius:
        raise ParameterError("thickness", thickness, f"(0, {radius:.6g}) mm, the upper bound being the "
                             "circumscribed sphere's radius R of this solid (the shell spans R - thickness to R)")
    return thickness


def planar_module_mesh(module: Module, thickness: float) -> trimesh.Trimesh:
    """The planar module extruded to `thickness` (mm) along +z, as a closed solid."""
    check_range("thickness", thickness, 0.0, np.inf, lo_open=True, hi_open=True)
    return extrude_polygon(module.polygon, thickness, engine="triangle")


def spherical_module_mesh(module: Module, thickness: float, max_area: float | None = None) -> trimesh.Trimesh:
    """The spherical module as a closed shell between radii R - thickness and R (mm).

    The planar outline is triangulated (boundary kept as sampled, no Steiner
    points on it) and mapped back onto the sphere by the inverse azimuthal
    equidistant projection, so the shell's edge is exactly the module outline.
    """
    R = module.chart.radius
    check_thickness(thickness, R)
    poly = module.polygon
    area = max_area or poly.area / 400
    v2, faces = triangulate_polygon(poly, engine="triangle", triangle_args=f"pYq20a{area:.6g}")
    outer = module.chart.inverse(v2)
    inner = outer * (R - thickness) / R
    n = len(v2)
    # Boundary edges are those used by one triangle; their orientation follows the faces.
    edges = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = edges[count[inv.ravel()] == 1]
    a, b = boundary[:, 0], boundary[:, 1]
    walls = np.vstack([np.column_stack([b, a, a + n]), np.column_stack([b, a + n, b + n])])
    tri = np.vstack([faces, faces[:, ::-1] + n, walls])
    return trimesh.Trimesh(np.vstack([outer, inner]), tri, process=True)


def modules_record(topo: Topology) -> dict:
    """The JSON description of every module: outlines (mm), neighbours by edge, docking features."""
    return {
        "format": "puzzlebot.modules/1",
        "solid": topo.solid.name,
        "edge_mm": topo.solid.edge,
        "sphere_radius_mm": topo.radius,
        "curve": {k: v for k, v in vars(topo.curve).items()},
        # The planar outlines of neighbours are not complements (one chart per module): see planar_tab_misfit.
        "planar_tab_misfit": planar_tab_misfit(topo),
        "modules": [
            {
                "index": m.index,
                "limbs": m.n_limbs,
                "planar_outline_mm": m.planar,
                "spherical_outline_mm": m.spherical,
                "edge_start": list(m.edge_start),
                "neighbours": [{"edge": k, "module": nb, "their_edge": nk} for k, (nb, nk) in enumerate(m.neighbours)],
                "features": [
                    {"edge": f.slot, "position": f.k, "kind": f.kind, "row": f.row, "side": f.side,
                     "neck_width_mm": f.neck_width, "bottom_width_mm": f.bottom_width,
                     "neck_mm": f.neck, "bottom_mm": f.bottom, "outline_mm": f.outline}
                    for f in m.features
                ],
            }
            for m in topo.modules
        ],
    }


def module_meshes(topo: Topology, thickness: float) -> list[tuple[str, trimesh.Trimesh]]:
    """The first module of each type, planar and spherical: (file stem, mesh) pairs, built in memory."""
    check_thickness(thickness, topo.radius)
    meshes, seen = [], set()
    for m in topo.modules:
        if m.n_limbs in seen:
            continue
        seen.add(m.n_limbs)
        for kind, mesh in (("planar", planar_module_mesh(m, thickness)),
                           ("spherical", spherical_module_mesh(m, thickness))):
            meshes.append((f"module{m.index}_{m.n_limbs}limb_{kind}", mesh))
    return meshes


def save_meshes(meshes: list[tuple[str, trimesh.Trimesh]], out: Path, formats=("stl", "obj")) -> list[Path]:
    """Write meshes from `module_meshes` under `out` in each format; return the paths."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for stem, mesh in meshes:
        for fmt in formats:
            path = out / f"{stem}.{fmt}"
            mesh.export(path)
            written.append(path)
    return written


def write_meshes(topo: Topology, out: Path, thickness: float, formats=("stl", "obj")) -> list[Path]:
    """Write the first module of each type, planar and spherical, in each format; return the paths.

    Every mesh is built before any file is written.
    """
    return save_meshes(module_meshes(topo, thickness), out, formats)
