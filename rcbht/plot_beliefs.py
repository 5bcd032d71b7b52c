"""Pictures of the pRCBHT beliefs (matplotlib PNG).

* :func:`plot_llb_beliefs` (like the paper's Fig. 6): per axis (rows) and automaton state
  (columns) the belief of each of the six LLBs over time.
* :func:`plot_hlb_beliefs` (like Fig. 7): the HLB belief curve B(t) of the three states with the
  SVL thresholds and the transitional windows the verdict looks at.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from rcbht.prcbht import BeliefTrace
from rcbht.state_llbs import AXES, PROB_LLBS, STATES
from rcbht.writers import save_figure_atomic

LLB_COLOURS = {"FX": "tab:blue", "CT": "tab:red", "PS": "tab:green", "PL": "tab:olive",
               "SH": "tab:purple", "AL": "tab:orange"}
STATE_COLOURS = {"Rotation": "magenta", "Snap": "tab:blue", "Mating": "black"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_llb_beliefs(trace: BeliefTrace, path: str | Path) -> Path:
    """Fig. 6-like grid of LLB beliefs per axis and state."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(AXES), len(STATES), figsize=(12, 11), sharey=True,
                             squeeze=False)
    for c, state in enumerate(STATES):
        obs = trace.observations[state]
        bel, valid = trace.llb_beliefs[state]
        for r, axis in enumerate(AXES):
            ax = axes[r, c]
            if len(obs.t_s) == 0:
                ax.text(0.5, 0.5, "unreached", ha="center", va="center",
                        transform=ax.transAxes, color="grey")
            else:
                for i, llb in enumerate(PROB_LLBS):
                    ax.plot(obs.t_s, np.where(valid[:, r], bel[:, r, i], np.nan),
                            color=LLB_COLOURS[llb], lw=1.2, label=llb)
            ax.set_ylim(-0.05, 1.05)
            if c == 0:
                ax.set_ylabel(f"{axis}\nbelief")
            if r == 0:
                ax.set_title(state)
            if r == len(AXES) - 1:
                ax.set_xlabel("time [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if not handles:
        for ax in axes.flat:
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                break
    fig.suptitle(f"LLB beliefs per axis and state — {trace.trial}", y=0.995, fontsize=10)
    if handles:
        fig.legend(handles, labels, loc="upper center", ncol=6, bbox_to_anchor=(0.5, 0.975))
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return save_figure_atomic(fig, path, 100)


def plot_hlb_beliefs(trace: BeliefTrace, thresholds: Mapping[str, float], window: int,
                     path: str | Path, verdict: Mapping | None = None) -> Path:
    """Fig. 7-like HLB belief curve with the SVL thresholds and transitional windows."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.2))
    for state in STATES:
        t = trace.observations[state].t_s
        curve = trace.hlb[state]
        if len(t) == 0:
            continue
        ax.plot(t, np.where(curve.valid, curve.values, np.nan), color=STATE_COLOURS[state],
                lw=1.5, label=f"B(t) {state}")
        theta = thresholds[state]
        ax.hlines(theta, t[0], t[-1], colors="red", linestyles="--", lw=1)
        ax.text(t[0], theta + 0.015, f"θ {state} = {theta:.3f}", color="red", fontsize=8)
        w0 = t[max(0, len(t) - window)]
        ax.axvspan(w0, t[-1], color="green", alpha=0.12)
    for frac in (1 / 3, 2 / 3, 1.0):
        ax.axhline(frac, color="grey", lw=0.5, ls=":")
    ax.set_ylim(0, 1.08)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("HLB belief B(t)")
    title = f"HLB beliefs and SVL thresholds\n{trace.trial}"
    if verdict is not None:
        title += f": {verdict['verdict']}"
        if verdict.get("failed_state"):
            title += f" (failed state {verdict['failed_state']})"
        notes = [f"{st}: {verdict['beliefs'][st]['status']}" for st in STATES
                 if verdict["beliefs"][st]["status"] in ("unreached", "degenerate")]
        if notes:
            ax.text(0.01, 0.97, "; ".join(notes), transform=ax.transAxes, va="top",
                    fontsize=8, color="grey")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return save_figure_atomic(fig, path, 100)
