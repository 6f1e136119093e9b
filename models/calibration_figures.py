"""Figures of the calibration loop: model against markers (the paper's Fig. 5(b)), slip against cycle, the ladder."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402

from fem.io import save_figure  # noqa: E402

ARROW_GAIN = 10.0  # error arrows are drawn this many times longer than they are


def _save(fig, path) -> Path:
    return save_figure(fig, path, dpi=130, bbox_inches="tight")


def plot_compare(model, values: dict, path: Path, level: int = -1) -> Path:
    """Deformed mesh of a level with measured and predicted markers and the error arrows (x ARROW_GAIN)."""
    data = model.data
    mesh, u, mech = model.mesh(values, level)
    pred = model.fields(values)[level]
    meas = data.displacement[level]
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ax.triplot(mesh.points[:, 0], mesh.points[:, 1], mesh.linear_triangles, color="0.85", lw=0.3)
    x = mesh.points + u
    ax.triplot(x[:, 0], x[:, 1], mesh.linear_triangles, color="tab:blue", lw=0.3, alpha=0.6)
    p, m = data.reference + pred, data.reference + meas
    ax.plot(*m.T, "o", color="tab:red", ms=5, label="measured")
    ax.plot(*p.T, "x", color="k", ms=6, label="predicted")
    d = m - p
    ax.quiver(p[:, 0], p[:, 1], d[:, 0], d[:, 1], angles="xy", scale_units="xy", scale=1.0 / ARROW_GAIN,
              color="tab:red", width=0.004, label=f"error x{ARROW_GAIN:g}")
    for i, mid in enumerate(data.marker_ids):
        ax.annotate(mid, m[i], textcoords="offset points", xytext=(4, 4), fontsize=7)
    e = np.linalg.norm(meas - pred, axis=1)
    ax.set_title(f"{data.position} tab at {data.currents[level]:g} A: mean marker error {e.mean():.3f} mm\n"
                 f"(grey: reference mesh, blue: deformed; arrows: error x{ARROW_GAIN:g})", fontsize=9)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return _save(fig, path)


def plot_ladder(ladder: dict, path: Path) -> Path:
    """Mean and max marker error after each effect added in turn, with the noise floor."""
    steps = ladder["steps"]
    labels = ["model"] + [f"+ {s['added']}" for s in steps[1:]]
    fig, ax = plt.subplots(figsize=(1.4 * len(steps) + 2.5, 3.6))
    xs = np.arange(len(steps))
    ax.bar(xs, [s["mean_error_mm"] for s in steps], color="tab:blue", label="mean error")
    ax.plot(xs, [s["max_error_mm"] for s in steps], "o-", color="tab:red", label="max error")
    ax.axhline(steps[0]["noise_floor_mm"], color="k", ls="--", lw=1, label="noise floor")
    ax.set_xticks(xs, labels, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("marker error (mm)")
    ax.set_title("error after each effect added", fontsize=9)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_slip(model, values: dict, path: Path) -> Path:
    """Measured (with one-sigma bars, the model's own error included) and predicted slip against cycle,
    one panel per docking position."""
    data = model.data
    pred = model.fields(values)
    sigma = model.observations.sigma.reshape(pred.shape)
    n = len(data.positions)
    fig, axes = plt.subplots(1, n, figsize=(2.6 * n + 0.6, 3.0), sharey=True, squeeze=False)
    for j, (ax, name) in enumerate(zip(axes[0], data.positions)):
        ax.errorbar(data.cycles, data.slip[:, j], yerr=sigma[:, j], fmt="o", color="tab:red", ms=4, capsize=2,
                    label="measured")
        ax.plot(data.cycles, pred[:, j], "x-", color="k", ms=6, label="predicted")
        e = np.abs(data.slip[:, j] - pred[:, j])
        ax.set_title(f"{name}: mean error {e.mean():.3f} mm", fontsize=9)
        ax.set_xlabel("cycle")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[0][0].set_ylabel("slip (mm)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{data.scenario} gait, period {data.period:g} s, {data.current:g} A", fontsize=9)
    return _save(fig, path)
