"""A picture of one trial: the six wrench axes with the automaton states shaded (Fig. 5 style).

Only the signal and the states are drawn (no taxonomy labels: those belong to ``rcbht``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

STATE_COLOURS = {
    "Approach": "#dddddd",
    "Rotation": "#f4c7a1",
    "Snap": "#a9d3f2",
    "Mating": "#b9e4b4",
    "Abort": "#f2a3a3",
    "Recover": "#dcc6ef",
}
AXES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


def plot_wrench_states(
    path: str | os.PathLike,
    time_s: np.ndarray,
    wrench: np.ndarray,
    states: Sequence[tuple[str, float]],
    title: str = "",
    frame: str = "W",
) -> None:
    """Write a PNG: six stacked axes (N, N m) over time, background shaded per state.

    ``states`` is a list of (name, start time s); each lasts until the next start or the end.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    time_s = np.asarray(time_s, float)
    wrench = np.asarray(wrench, float)
    fig, axs = plt.subplots(6, 1, figsize=(9, 10), sharex=True)
    t_end = float(time_s[-1]) if time_s.size else 0.0
    spans = [
        (name, t0, states[i + 1][1] if i + 1 < len(states) else t_end)
        for i, (name, t0) in enumerate(states)
    ]
    for k, ax in enumerate(axs):
        for name, t0, t1 in spans:
            ax.axvspan(t0, t1, color=STATE_COLOURS.get(name, "#eeeeee"), alpha=0.6, lw=0)
        ax.plot(time_s, wrench[:, k], color="k", lw=0.8)
        unit = "N" if k < 3 else "N m"
        ax.set_ylabel(f"{AXES[k]}_{frame} ({unit})")
        ax.grid(alpha=0.3)
    for name, t0, t1 in spans:
        axs[0].text((t0 + t1) / 2, 1.02, name, transform=axs[0].get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=8)
    axs[-1].set_xlabel("time (s)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90, metadata={"Software": None})  # no version stamp: same bytes
    plt.close(fig)
