"""Export of meshes and fields: VTU for ParaView (meshio) and PNG plots of undeformed and deformed meshes.

Lengths in mm; displacements are written as 3-vectors with z = 0, as ParaView expects.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from fem.mesh import Mesh
from fem.result import Result


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside `path` to write to; renamed onto `path` when the block ends without error.

    A reader never sees a half-written file, and a killed writer leaves the previous
    version in place. The temporary name keeps the suffix, so writers that choose a
    format by it (matplotlib, meshio, ffmpeg) write the one `path` asks for; it is
    created by the writer with the umask's mode. The folder is made if missing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.stem}.{os.getpid()}.{uuid.uuid4().hex}{path.suffix}"
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def save_figure(fig, path: str | Path, **savefig_kw) -> Path:
    """Write a matplotlib figure to `path` atomically (`atomic_path`), close it, return the path."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, **savefig_kw)
    finally:
        plt.close(fig)
    return Path(path)


def write_vtu(path: str | Path, mesh: Mesh, displacement: np.ndarray | None = None,
              point_data: dict | None = None, cell_data: dict | None = None) -> Path:
    """Write the mesh with its displacement (n, 2) and extra fields to a .vtu file; returns the path.

    Element sets are written as 0/1 cell fields ("set:<name>") so regions can be filtered in ParaView.
    """
    import meshio

    path = Path(path)
    points = np.column_stack([mesh.points, np.zeros(mesh.n_nodes)])
    pdata = {}
    if displacement is not None:
        u = np.asarray(displacement, dtype=np.float64)
        if u.shape != (mesh.n_nodes, 2):
            raise ValueError(f"displacement has shape {u.shape}; expected ({mesh.n_nodes}, 2)")
        pdata["displacement"] = np.column_stack([u, np.zeros(mesh.n_nodes)])
    for name, value in (point_data or {}).items():
        pdata[name] = np.asarray(value)
    cdata = {}
    for name, idx in mesh.element_sets.items():
        flag = np.zeros(mesh.n_elements)
        flag[idx] = 1.0
        cdata[f"set:{name}"] = [flag]
    for name, value in (cell_data or {}).items():
        cdata[name] = [np.asarray(value)]
    cell_type = "triangle" if mesh.order == 1 else "triangle6"  # VTK's node order is the mesh's
    with atomic_path(path) as tmp:
        meshio.Mesh(points, [(cell_type, mesh.triangles)], point_data=pdata, cell_data=cdata).write(tmp)
    return path


def write_result(directory: str | Path, result: Result, stem: str = "state") -> list[Path]:
    """One .vtu per stored state (`<stem>_000.vtu`, ...) with displacement and reaction; returns the paths."""
    directory = Path(directory)
    paths = []
    for k, (u, r) in enumerate(zip(result.displacements, result.reactions)):
        reaction = np.column_stack([r, np.zeros(len(r))])
        paths.append(write_vtu(directory / f"{stem}_{k:03d}.vtu", result.mesh, u, {"reaction": reaction}))
    return paths


def plot_deformed(path: str | Path, mesh: Mesh, displacement: np.ndarray, title: str = "",
                  scale: float = 1.0) -> Path:
    """PNG of the undeformed (grey) and deformed (blue, displacement x scale) meshes; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    x = mesh.points + scale * np.asarray(displacement)
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=120)
    ax.triplot(Triangulation(*mesh.points.T, mesh.linear_triangles), color="0.75", lw=0.4)
    ax.triplot(Triangulation(*x.T, mesh.linear_triangles), color="tab:blue", lw=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return save_figure(fig, path)
