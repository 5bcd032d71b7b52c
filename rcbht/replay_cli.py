"""``rcbht replay``: stream a recorded trial through the online verifier (registered in
:mod:`rcbht.cli`), printing the verdict timeline; bad input is one line, exit code 2."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rcbht.cli import CommandError


def _format(v, t0: float) -> str:
    return f"  t = {v.t_s:8.3f} s  (+{v.t_s - t0:7.3f})  {v.status:<15} {v.state}"


def cmd_replay(args: argparse.Namespace) -> int:
    from rcbht.online import SampleError, replay
    from rcbht.prcbht import PRCBHT, ModelError, load_bundled
    from rcbht.taxonomy import AnalysisError
    from rcbht.trial import TrialFormatError, read_trial

    if not args.speed >= 0:
        raise CommandError(f"--speed {args.speed}: must be >= 0 (0 = as fast as possible)")
    try:
        model = PRCBHT.load(args.model) if args.model else load_bundled()
    except ModelError as exc:
        raise CommandError(str(exc)) from None
    trial_dir = Path(args.trial_dir)
    try:
        trial = read_trial(trial_dir)
    except (TrialFormatError, FileNotFoundError, ValueError) as exc:
        raise CommandError(str(exc).splitlines()[0] or f"{trial_dir}: unreadable trial") from None
    t0 = float(trial.time_s[0])
    if not args.json:
        print(f"{trial.name}: {trial.n_samples} samples, {trial.t_end_s - t0:.3f} s, "
              f"speed {'max' if args.speed == 0 else f'{args.speed:g}x'}")

    def show(v):
        if not args.json:
            print(_format(v, t0), flush=True)

    try:
        res = replay(trial, model, speed=args.speed, on_change=show,
                     on_gap="flag" if args.flag_gaps else "error")
    except SampleError as exc:
        raise CommandError(f"{trial_dir}: {exc}") from None
    except AnalysisError as exc:
        raise CommandError(str(exc).splitlines()[0]) from None
    final = res.final
    us = res.update_s * 1e6
    if args.json:
        print(json.dumps({"trial": trial.name, "final": final,
                          "timeline": [{"t_s": v.t_s, "status": v.status, "state": v.state,
                                        "level": v.level} for v in res.timeline],
                          "gaps": res.verifier.gaps,
                          "update_median_us": float(sorted(us)[len(us) // 2])}, indent=1))
        return 0
    head = f"final: {final['verdict']}"
    if final["failed_state"]:
        head += f" (failed state {final['failed_state']})"
    parts = [f"{s} {final['beliefs'][s]['belief']:.3f} vs θ {final['beliefs'][s]['threshold']:.3f}"
             for s in ("Rotation", "Snap", "Mating")]
    print(head + "; " + "; ".join(parts))
    first_fail = next((v for v in res.timeline if v.failing), None)
    if first_fail is not None:
        print(f"first 'failing' at t = {first_fail.t_s:.3f} s "
              f"({trial.t_end_s - first_fail.t_s:.3f} s before the end of the log)")
    for g0, g1 in res.verifier.gaps:
        print(f"gap: {g0:.3f} .. {g1:.3f} s")
    return 0


def add_replay(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay", help="stream a recorded trial through the online pRCBHT verifier",
        description="Feed a trial's wrench log sample by sample to the online verifier "
                    "(rcbht.online.OnlineVerifier), entering the state file's transitions at "
                    "their times, and print the running verdict each time it changes, then "
                    "the final verdict (equal to `rcbht verify` with the same pRCBHT model).")
    p.add_argument("trial_dir", metavar="TRIAL_DIR", help="trial folder (R_Torques.dat, "
                   "R_State.dat)")
    p.add_argument("--model", metavar="M", help="pRCBHT model JSON (default: the bundled one)")
    p.add_argument("--speed", type=float, default=0.0, metavar="X",
                   help="multiple of real time (default 0: as fast as possible)")
    p.add_argument("--flag-gaps", action="store_true",
                   help="accept gaps of many periods (flagged, the filter samples inside "
                        "them invalid) instead of stopping with an error")
    p.add_argument("--json", action="store_true", help="print the timeline as JSON")
    p.set_defaults(func=cmd_replay)
