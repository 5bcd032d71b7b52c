"""A picture of one trial's taxonomy, like the paper's Fig. 5 (matplotlib, Agg backend).

Six stacked panels (Fx..Mz): the wrench signal, the regression segments of the primitive
layer, the motion-composition labels above the signal, the LLB labels as coloured bars along
the bottom of each panel, and the automaton states shaded and named at the top.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from .taxonomy import Taxonomy

_STATE_COLOURS = ("#f2f2f2", "#dbe9f6", "#fde5c8", "#dcefd7", "#eadcf2")
_LLB_COLOURS = {"FX": "#4c72b0", "CT": "#c44e52", "PS": "#55a868", "PL": "#8172b2",
                "AL": "#ccb974", "SH": "#64b5cd", "U": "#999999", "N": "#bbbbbb"}
_UNITS = {"F": "N", "M": "N·m"}


def plot_taxonomy(taxonomy: Taxonomy, path: Path | str, *, dpi: int = 110,
                  mc_labels: bool = True) -> Path:
    """Write the figure of ``taxonomy`` to ``path`` (PNG) and return the path."""
    path = Path(path)
    trial = taxonomy.trial
    t = trial.time_s
    t_end = float(t[-1])
    fig, axs = plt.subplots(6, 1, figsize=(13, 15), sharex=True)
    states = [(n, a, b) for n, a, b in taxonomy.state_intervals() if b > a]
    for k, (name, ax_tax) in enumerate(taxonomy.axes.items()):
        ax = axs[k]
        y = trial.wrench[:, k]
        for s, (_name, a, b) in enumerate(states):
            ax.axvspan(a, min(b, t_end), color=_STATE_COLOURS[s % len(_STATE_COLOURS)],
                       zorder=0)
        ax.plot(t, y, color="0.55", lw=0.6, zorder=1)
        # regression segments: the fitted line through each primitive's mid value
        for avg, _mx, _mn, start, finish, grad, _lbl in ax_tax.raw_primitives.tolist():
            mid = (start + finish) / 2
            ax.plot([start, finish], [avg + grad * (start - mid), avg + grad * (finish - mid)],
                    color="k", lw=1.1, zorder=2)
        lo, hi = float(y.min()), float(y.max())
        span = hi - lo if hi > lo else 1.0
        ax.set_ylim(lo - 0.35 * span, hi + 0.3 * span)
        if mc_labels:
            for lbl, (a, b) in zip(ax_tax.composition_labels(),
                                   ax_tax.composition_intervals(), strict=True):
                ax.text((a + b) / 2, hi + 0.08 * span, lbl, fontsize=6, ha="center",
                        color="#333333", zorder=3, clip_on=True)
        bar_y, bar_h = lo - 0.3 * span, 0.12 * span
        for lbl, (a, b) in zip(ax_tax.llb_labels(), ax_tax.llb_intervals(), strict=True):
            ax.add_patch(plt.Rectangle((a, bar_y), max(b - a, 1e-6), bar_h,
                                       color=_LLB_COLOURS.get(lbl, "#999999"), zorder=3))
            ax.text((a + b) / 2, bar_y + bar_h / 2, lbl, fontsize=6, ha="center",
                    va="center", color="white", zorder=4, clip_on=True)
        ax.set_ylabel(f"{name} ({_UNITS[name[0]]})")
        ax.grid(alpha=0.25, lw=0.4)
    for sname, a, b in states:
        axs[0].text((a + min(b, t_end)) / 2, 1.02, sname, transform=axs[0].get_xaxis_transform(),
                    ha="center", fontsize=9)
    axs[-1].set_xlabel("time (s)")
    axs[-1].set_xlim(float(t[0]), t_end)
    verdict = ""
    if taxonomy.hlb is not None:
        verdict = f"  HLB {list(taxonomy.hlb)}: {taxonomy.verdict}"
        if taxonomy.failed_state:
            verdict += f" ({taxonomy.failed_state})"
    fig.suptitle(f"{trial.name} — RCBHT ({taxonomy.profile.name}){verdict}", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
