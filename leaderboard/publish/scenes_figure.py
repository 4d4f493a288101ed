"""The picture of every layout's synthesized reaches: one panel per layout with its targets,
start positions and hand paths (top view, metres, world frame)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from human_models import LAYOUT_NAMES, ReachDataset, get_layout
from human_models.fileio import save_figure
from human_models.synthesis import synthesize

#: most reaches per layout in the figure (a layout of many targets gets one reach per target)
FIGURE_REACHES = 60


def synthesize_all(
    n_per_class: int = 5, seed: int = 0, *, progress: bool = True
) -> dict[str, tuple[ReachDataset, float]]:
    """Synthesize every layout; returns name -> (dataset, seconds it took)."""
    from tqdm.auto import tqdm

    out = {}
    for name in tqdm(LAYOUT_NAMES, desc="synthesizing", disable=not progress):
        n = max(1, min(n_per_class, FIGURE_REACHES // get_layout(name).n_targets))
        t0 = time.perf_counter()
        ds = synthesize(name, n_per_class=n, subjects=4, seed=seed)
        out[name] = (ds, time.perf_counter() - t0)
    return out


def plot_layouts(datasets: dict[str, ReachDataset], out_path: str | Path) -> Path:
    """Write a PNG with one top-view panel per layout."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_path = Path(out_path)
    names = list(datasets)
    cols = 3
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.6 * rows), squeeze=False)
    cmap = plt.get_cmap("tab10")
    for ax, name in zip(axes.ravel(), names, strict=False):
        ds = datasets[name]
        lay = get_layout(name)
        for tr in ds:
            h = tr.hand[np.all(np.isfinite(tr.hand), axis=1)]
            color = cmap(tr.target % 10)
            ax.plot(h[:, 1], h[:, 0], lw=0.6, alpha=0.55, color=color)
        k = lay.n_targets
        size = 8 if k > 20 else 60
        ax.scatter(lay.targets[:, 1], lay.targets[:, 0], s=size, marker="s", c="k", label="targets")
        ax.scatter(
            lay.starts[:, 1], lay.starts[:, 0], s=50, marker="^", c="tab:red", label="starts"
        )
        ax.scatter(
            lay.robot_base[1], lay.robot_base[0], s=90, marker="*", c="tab:purple", label="robot"
        )
        ax.set_title(f"{name}  (K={k}, {len(ds)} reaches)")
        ax.set_xlabel("y [m] (person's left →)")
        ax.set_ylabel("x [m] (away from the person)")
        ax.invert_xaxis()
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    axes.ravel()[0].legend(loc="lower left", fontsize=8)
    fig.suptitle("reach-envs: synthesized hand paths (top view)")
    fig.tight_layout()
    save_figure(fig, out_path, dpi=110)
    plt.close(fig)
    return out_path
