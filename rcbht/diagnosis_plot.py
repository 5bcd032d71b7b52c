"""Picture of a diagnoser's held-out estimates: estimated against true offset per component."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from rcbht.writers import save_figure_atomic

_COMPONENTS = (("dx", 1000.0, "mm"), ("dy", 1000.0, "mm"), ("dyaw", 1000.0, "mrad"))
_TYPES = ("x", "y", "yaw")


def plot_cross_validation(rows: Sequence[Mapping], path: str | Path,
                          title: str = "grouped cross-validation", dpi: int = 100) -> Path:
    """PNG with one panel per component (dx, dy, dyaw): the held-out estimate against the
    truth of every trial of :func:`rcbht.diagnosis.cross_validate` (or ``evaluate``)
    ``rows``; filled marks: the diagnosed type is right, crosses: wrong; the diagonal is a
    perfect estimate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.3))
    n_ok = sum(bool(r["type_ok"]) for r in rows)
    for j, (ax, (name, scale, unit)) in enumerate(zip(axes, _COMPONENTS, strict=True)):
        true = [scale * r["true"][j] for r in rows]
        est = [scale * r["estimate"][j] for r in rows]
        dominant = [r["true_type"] == _TYPES[j] for r in rows]
        for ok, marker in ((True, "o"), (False, "x")):
            for dom, colour in ((True, "tab:blue"), (False, "tab:grey")):
                sel = [i for i, r in enumerate(rows)
                       if bool(r["type_ok"]) == ok and dominant[i] == dom]
                if not sel:
                    continue
                label = (f"{'dominant' if dom else 'other'} component, type "
                         f"{'right' if ok else 'wrong'}")
                ax.scatter([true[i] for i in sel], [est[i] for i in sel], s=18, marker=marker,
                           c=colour, alpha=0.75, label=label,
                           linewidths=1.2 if marker == "x" else 0.0)
        lim = max([abs(v) for v in true + est] + [1e-9]) * 1.08
        ax.plot([-lim, lim], [-lim, lim], "k:", lw=1)
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_xlabel(f"true {name} ({unit})")
        ax.set_ylabel(f"held-out estimate {name} ({unit})")
        ax.set_title(name)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"deviation diagnosis, {title}: type right in {n_ok} of "
                 f"{len(rows)} trials", fontsize=10)
    fig.tight_layout()
    return save_figure_atomic(fig, path, dpi)
