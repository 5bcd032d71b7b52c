"""See the parts snap without a display: `python -m robots.demo --out DIR` writes

- `start.png`, `seated.png`: the scene before and after the nominal straight insertion;
- `insertion.gif`: the nominal insertion, animated (TinyRenderer);
- `signatures.png`: Fz (world frame, pivot.md sign) of the nominal insertion and of a 3 mm
  lateral-offset jam, with the hooks-engaged ground truth.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from robots.kinematics import HiroKinematics
from robots.trials import StraightInsertion, insertion_signature, run_straight_insertion
from robots.world import SnapWorld


def plot_signatures(path: Path, runs: dict[str, dict[str, np.ndarray]]) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robots.urdf_xml import write_atomic
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 1]})
    for name, log in runs.items():
        a1.plot(log["t"], log["wrench_world"][:, 2], label=name)
        a2.plot(log["t"], log["hooks_engaged"], label=name)
    a1.set_ylabel("Fz in W [N] (+ = pushing down)")
    a1.legend()
    a1.grid(alpha=0.3)
    a2.set_ylabel("hooks engaged")
    a2.set_xlabel("time [s]")
    a2.grid(alpha=0.3)
    fig.suptitle("Straight insertion of the 4-snap cover (200 Hz sensor samples)")
    fig.tight_layout()
    out = write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Pictures of a simulated snap insertion.")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--size", default="400x300", help="image size WxH")
    args = ap.parse_args(argv)
    try:
        w_, h_ = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"--size: expected WxH, got {args.size!r}", file=sys.stderr)
        return 2
    out = Path(args.out)
    kin = HiroKinematics()
    world = SnapWorld()
    world.snapshot(out / "start.png", (w_, h_), "side")
    world.start_recording(out / "insertion.gif", fps=15, size=(w_, h_), view="close")
    nominal = run_straight_insertion(world, StraightInsertion(), kin)
    world.stop_recording()
    world.snapshot(out / "seated.png", (w_, h_), "close")
    world.reset(0)
    jam = run_straight_insertion(world, StraightInsertion(offset_m=(-0.003, 0.0)), kin)
    world.close()
    plot_signatures(out / "signatures.png", {"nominal": nominal, "3 mm offset (jam)": jam})
    for name, log in (("nominal", nominal), ("jam", jam)):
        s = insertion_signature(log)
        print(f"{name}: peak {s['peak_N']:.1f} N, crest drop {s['crest_drop_N_per_s']:.0f} N/s, "
              f"seated {s['seated_N']:.1f} N, engaged {s['engaged_final']}")
    print(f"wrote {out}/start.png, seated.png, insertion.gif, signatures.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
