"""The figure of an `evaluate` summary."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from baselines.rl.runs import SUMMARY_ROWS
from human_models.fileio import save_figure


def plot_summary(summary: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Bar plot of mean reward and decision time (s) with 95 % CIs for every evaluated policy
    of an `evaluate` summary, saved to `path` (returned)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in SUMMARY_ROWS if n in summary]
    algo = summary.get("algo", "RL")
    labels = {
        "policy": f"{algo}\n(argmax)",
        "policy_sampled": f"{algo}\n(sampled)",
        "threshold_rule": "threshold\nrule",
    }
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.4))
    for ax, metric, title in zip(
        axes, ("reward", "decision_time_s"), ("mean reward", "decision time (s)"), strict=True
    ):
        m = np.array([summary[n][metric]["mean"] for n in names])
        lo = np.array([summary[n][metric]["lo"] for n in names])
        hi = np.array([summary[n][metric]["hi"] for n in names])
        ax.bar(range(len(names)), m, yerr=[m - lo, hi - m], capsize=4, color="C0")
        ax.set_xticks(range(len(names)), [labels.get(n, n) for n in names])
        ax.set_title(title)
    fig.suptitle(
        f"{summary.get('env_id', '')}: {summary.get('episodes', '')} test episodes, 95 % CI"
    )
    fig.tight_layout()
    path = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path
