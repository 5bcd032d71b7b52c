"""Picture of one SnapVerifier verdict: per-state success belief and the features behind it."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from rcbht.writers import save_figure_atomic


def plot_verdict(result: Mapping, path: str | Path, dpi: int = 100) -> Path:
    """PNG with (left) P(success) knowing the states up to Rotation, Snap, Mating, and
    (right) the top feature contributions to the log-odds of success (`verify(top_k>0)`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2),
                                   gridspec_kw={"width_ratios": [1, 1.6]})
    states = list(result["beliefs"])
    values = [result["beliefs"][s] for s in states]
    cut = float(result.get("threshold", 0.5))
    colours = ["tab:green" if v >= cut else "tab:red" for v in values]
    ax0.bar(states, values, color=colours)
    ax0.axhline(cut, color="k", ls=":", lw=1, label=f"threshold {cut:.2f}")
    ax0.legend(fontsize=8, loc="upper right")
    ax0.set_ylim(0, 1)
    ax0.set_ylabel("P(success | states so far)")
    for s in states:
        if s not in result.get("states_reached", states):
            ax0.text(states.index(s), 0.05, "unreached", ha="center", rotation=90)
    title = f"{result['trial']}: {result['verdict']}"
    if result.get("failed_state"):
        title += f" (failed state: {result['failed_state']})"
    ax0.set_title(title, fontsize=9)
    top = list(result.get("top_features", []))[::-1]
    if top:
        ax1.barh([f["feature"] for f in top], [f["contribution"] for f in top],
                 color=["tab:green" if f["contribution"] > 0 else "tab:red" for f in top])
        ax1.axvline(0, color="k", lw=0.8)
        ax1.tick_params(axis="y", labelsize=7)
        ax1.set_xlabel("contribution to log-odds of success")
        ax1.set_title("features that drove the verdict", fontsize=9)
    else:
        ax1.axis("off")
    fig.tight_layout()
    return save_figure_atomic(fig, path, dpi)
