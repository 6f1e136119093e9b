"""Figures of the module topology (the paper's Fig. 3), drawn with matplotlib off-screen."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from fem.io import save_figure  # noqa: E402
from models.export import spherical_module_mesh  # noqa: E402
from models.topology import Topology  # noqa: E402

_KIND_COLOUR = {"male": "tab:red", "female": "tab:blue"}


def save(fig, path: Path, dpi: int = 130) -> Path:
    """Lay out, write (making the folder) and close a figure; return its path."""
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi)


def plot_topology(topo: Topology, path: Path) -> Path:
    """Edge curve with its critical points, one planar module per type, and the assembled sphere."""
    types = {}
    for m in topo.modules:
        types.setdefault(m.n_limbs, m)
    fig = plt.figure(figsize=(5 * (2 + len(types)) * 0.8, 4.4))
    n_cols = 2 + len(types)

    ax = fig.add_subplot(1, n_cols, 1)
    xy = topo.curve.polyline()
    ax.plot(xy[:, 0], xy[:, 1], "k-", lw=1.2)
    for site in topo.curve.sites():
        for i in (*site.neck, *site.bottom):
            ax.plot(*xy[i], "o", color="red", ms=3)
        c = xy[list(site.bottom)].mean(axis=0)
        ax.annotate(f"{site.k}\n{site.row}\n{site.side}", c, ha="center", va="center", fontsize=6)
    ax.axhline(0, color="0.7", lw=0.5)
    ax.set_aspect("equal")
    ax.set_title(f"{type(topo.curve).__name__} on one edge (a = {topo.solid.edge:g} mm)", fontsize=9)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm), toward the face centre")

    for j, (n_limbs, m) in enumerate(sorted(types.items())):
        ax = fig.add_subplot(1, n_cols, 2 + j)
        p = np.vstack([m.planar, m.planar[:1]])
        ax.fill(p[:, 0], p[:, 1], color="0.85")
        ax.plot(p[:, 0], p[:, 1], "k-", lw=0.8)
        for f in m.features:
            o = np.vstack([f.outline, f.outline[:1]])
            ax.plot(o[:, 0], o[:, 1], color=_KIND_COLOUR[f.kind], lw=1.2)
        ax.set_aspect("equal")
        ax.set_title(f"planar module, {n_limbs} limbs\n(red: male tabs, blue: female slots)", fontsize=9)
        ax.set_xlabel("mm")

    ax = fig.add_subplot(1, n_cols, n_cols, projection="3d")
    elev, azim = 25.0, -60.0
    ax.view_init(elev=elev, azim=azim)
    # matplotlib does not depth-sort across collections: draw the near hemisphere only.
    el, az = np.radians(elev), np.radians(azim)
    view = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    cmap = plt.get_cmap("tab20")
    for m in topo.modules:
        mesh = spherical_module_mesh(m, thickness=topo.radius * 1e-3, max_area=m.polygon.area / 25)
        tris = mesh.vertices[mesh.faces]
        front = (tris.mean(axis=1) @ view > 0) & (mesh.face_normals @ view > 0)
        ax.add_collection3d(Poly3DCollection(tris[front], facecolor=cmap(m.index % 20), edgecolor="none"))
        s = np.vstack([m.spherical, m.spherical[:1]]) * 1.002
        s[s @ view < 0] = np.nan
        ax.plot(s[:, 0], s[:, 1], s[:, 2], "k-", lw=0.5)
    r = topo.radius
    ax.set_xlim(-r, r), ax.set_ylim(-r, r), ax.set_zlim(-r, r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    ax.set_title(f"{len(topo.modules)} modules on the {topo.solid.name}'s sphere (R = {r:.1f} mm)", fontsize=9)
    return save(fig, path)


def plot_mechanism(sim, path: Path) -> Path:
    """The paper's Fig. 7 for one position: undeformed and deformed mechanism, target boundary, interface points."""
    from matplotlib.collections import LineCollection

    mesh, mech = sim.mesh, sim.mechanism
    u = sim.result.displacement
    x = mesh.points + u
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), sharey=True)
    tab = mech.tab
    top = tab.tip[:, 1].max() + 1.0
    for ax, pts, title in ((axes[0], mesh.points, "undeformed"),
                           (axes[1], x, f"deformed, load fraction {sim.result.times[-1]:.2f}")):
        tri = mesh.linear_triangles
        ax.tripcolor(pts[:, 0], pts[:, 1], tri, np.zeros(len(tri)), cmap="Greys", vmin=-1, vmax=3,
                     edgecolors="0.55", linewidth=0.1)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x (mm)")
        for i in range(len(mech.wire_ends)):
            ends = [pts[mesh.nodes(f"wire{i}_{side}")].mean(axis=0) for side in ("left", "right")]
            ax.plot(*np.transpose(ends), color="tab:orange", lw=0.9, ls="--", marker="s", ms=3,
                    label="SMA wires" if i == 0 else None)
    axes[0].set_ylabel("y (mm), along the tab from its neck")
    # Target boundary: both sides turned vertical, rising from the fixed neck corners.
    for c in tab.neck:
        axes[1].plot([c[0], c[0]], [0.0, top], color="tab:green", lw=1.4,
                     label="target boundary" if c is tab.neck[0] else None)
    axes[0].plot(*mech.markers.T, "o", color="tab:red", ms=4, label="interface points (Eq. 4)")
    target = mech.markers + np.column_stack([mech.u_des, np.zeros(len(mech.u_des))])
    axes[1].plot(*(mech.markers + sim.marker_u).T, "o", color="tab:red", ms=4, label="interface points")
    axes[1].plot(*target.T, "x", color="tab:green", ms=6, label="desired (u_des)")
    axes[1].add_collection(LineCollection(np.stack([mech.markers + sim.marker_u, target], axis=1),
                                          colors="tab:red", lw=0.8))
    axes[0].legend(fontsize=7, loc="lower center")
    axes[1].legend(fontsize=7, loc="lower center")
    fig.suptitle(f"{tab.position} docking position, design {mech.design}: objective {sim.objective:.3g} mm^2, "
                 f"clearance {sim.clearance:.2f} mm", fontsize=10)
    return save(fig, path)
