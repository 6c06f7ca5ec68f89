"""Shared matplotlib helpers (Agg backend, small PNGs)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from reach_risk_ros.offline.reproduce.experiment_inputs import METHOD_NAMES
from reach_risk_ros.offline.reproduce.framework import PipelineRun

METHOD_COLOURS = {"hsrs": "#7f7f7f", "psrs": "#1f77b4", "psrs-3beta": "#ff7f0e",
                  "psrs-5beta": "#d62728"}
DPI = 80


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: Path) -> None:
    """Write a PNG and close the figure."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    pyplot().close(fig)


def plot_collision_curves(panels: list[tuple[dict[str, PipelineRun], str]], path: Path,
                          title: str, crash_time_s: float | None, threshold: float) -> None:
    """P_col over time, one line per method, one panel per variant (Figs. col_compare*)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.6), squeeze=False)
    for ax, (runs, subtitle) in zip(axes[0], panels, strict=True):
        for method, run in runs.items():
            ax.plot(run.times(), run.probabilities(), "-o", ms=3,
                    color=METHOD_COLOURS[method], label=METHOD_NAMES[method])
        ax.axhline(threshold, color="k", ls="--", lw=0.8, label=f"threshold {threshold}")
        if crash_time_s is not None:
            ax.axvline(crash_time_s, color="k", ls=":", label=f"crash {crash_time_s:.2f} s")
        ax.set(xlabel="t [s]", ylabel="P_col", title=subtitle, ylim=(-0.02, 1.02))
        ax.title.set_fontsize(9)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    save(fig, path)


def plot_distributions(estimates: dict[str, Any], origin: tuple[float, float], *,
                       ego_xy: tuple[float, float] | None, path: Path, title: str,
                       grid: Any) -> None:
    """SFRS position cells > 0.01 of every step, per method (paper Figs. SFRS_LK/LC/sim).

    ``estimates``: method -> SfrsEstimate or None; ``origin``: the vehicle's current road-frame
    position (the SFRS frame origin); ``ego_xy``: the ego's, if any.
    """
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9, 5), sharex=True, sharey=True)
    xs = grid.x_values
    ys = grid.y_values
    sc = None
    for ax, (method, est) in zip(axes.ravel(), estimates.items(), strict=False):
        if est is None:
            ax.set_title(f"{METHOD_NAMES[method]}: no SFRS")
            continue
        pos = est.positions.cpu().numpy()
        for k in range(pos.shape[0]):
            ix, iy = (pos[k] > 0.01).nonzero()
            sc = ax.scatter(origin[0] + xs[ix], origin[1] + ys[iy], c=pos[k][ix, iy],
                            cmap="viridis", vmin=0.0, vmax=1.0, s=18, marker="s")
        if ego_xy is not None:
            ax.plot(*ego_xy, "k^", ms=7, label="ego now")
        ax.plot(origin[0], origin[1], "r^", ms=7, label="vehicle now")
        ax.set_title(METHOD_NAMES[method], fontsize=9)
        ax.legend(fontsize=6, loc="lower right")
    if sc is not None:
        fig.colorbar(sc, ax=axes.ravel().tolist(), shrink=0.7, label="state probability")
    fig.suptitle(title, fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def plot_beliefs(panels: dict[str, tuple[list[float], list[tuple[float, ...]], tuple[float, ...]]],
                 path: Path, title: str) -> None:
    """Belief per beta over time, one panel per entry (paper Figs. belief_update*)."""
    plt = pyplot()
    n = len(panels)
    cols = 2
    rows = (n + 1) // 2
    fig, axes = plt.subplots(rows, cols, figsize=(9, 2.6 * rows), squeeze=False)
    for ax, (name, (times, beliefs, betas)) in zip(axes.ravel(), panels.items(), strict=False):
        for j, beta in enumerate(betas):
            ax.plot(times, [b[j] if len(b) > j else float("nan") for b in beliefs],
                    label=f"β = {beta:.2g}")
        ax.set(title=name, xlabel="t [s]", ylabel="belief", ylim=(-0.02, 1.02))
        ax.legend(fontsize=6)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    save(fig, path)
