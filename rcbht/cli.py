"""The ``rcbht`` command (thin over the library).

Structure: one ``_cmd_<name>(args) -> int`` function and one ``_add_<name>(subparsers)``
registration per subcommand, listed in ``SUBCOMMANDS``.  A command reports bad input as one
line on stderr (``rcbht <cmd>: error: <file>:<line>: ...``) and returns exit code 2, having
written nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

EXIT_BAD_INPUT = 2


class CommandError(Exception):
    """Bad input for a command: printed as one line, exit code 2."""


def find_trial_dirs(paths: Sequence[str | Path]) -> list[Path]:
    """The trial folders under `paths` (:func:`rcbht.trial.find_trials`); a missing path or
    no trial at all is a :class:`CommandError`."""
    from .trial import find_trials

    try:
        dirs = find_trials(paths)
    except FileNotFoundError as exc:
        raise CommandError(str(exc)) from None
    if not dirs:
        raise CommandError(f"no trial folder (holding R_Torques.dat or Torques.dat) under: "
                           f"{', '.join(map(str, paths))}")
    return dirs


# ------------------------------------------------------------------------------------------
# rcbht analyze


def _format_trial_report(tax) -> str:
    from .hlb import STATES

    lines = [f"{tax.trial.name}  ({tax.trial.n_samples} samples, profile {tax.profile.name})"]
    sd = " ".join(f"{v:g}" for v in tax.state_times_s)
    lines.append(f"  state vector [s]: {sd}")
    if tax.hlb is None:
        lines.append(f"  HLB: not computed ({tax.hlb_error})")
    else:
        verdict = tax.verdict + (f" (failed state: {tax.failed_state})"
                                 if tax.failed_state else "")
        lines.append(f"  HLB {' '.join(str(v) for v in tax.hlb)}  verdict: {verdict}")
    names = [n for n, _a, _b in tax.state_intervals()] or list(STATES[:1])
    for axis, ax in tax.axes.items():
        if tax.state_llbs is not None:
            parts = [f"{s}: {' '.join(tax.state_llbs[s][axis]) or '-'}" for s in names]
            lines.append(f"  {axis}  " + " | ".join(parts))
        else:
            lines.append(f"  {axis}  " + " ".join(ax.llb_labels()))
    return "\n".join(lines)


def _summary(tax, out: Path) -> dict:
    return {"trial": tax.trial.name, "path": str(tax.trial.path), "out": str(out),
            "profile": tax.profile.name, "hlb": None if tax.hlb is None else list(tax.hlb),
            "verdict": tax.verdict, "failed_state": tax.failed_state,
            "hlb_error": tax.hlb_error, "state_llbs": tax.state_llbs,
            "llbs": {a: [[lbl, t0, t1] for lbl, (t0, t1) in
                         zip(ax.llb_labels(), ax.llb_intervals(), strict=True)]
                     for a, ax in tax.axes.items()}}


def _cmd_analyze(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .profiles import get_profile
    from .taxonomy import AnalysisError, analyze
    from .trial import TrialFormatError, read_trial
    from .writers import write_taxonomy

    try:
        profile = get_profile(args.profile)
    except ValueError as exc:
        raise CommandError(f"--profile: {exc}") from None
    trial_dirs = find_trial_dirs(args.trial_dirs)
    names = [d.resolve().name for d in trial_dirs]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise CommandError(f"several trial folders are named {dupes[0]!r}; --out needs "
                           "unique names")
    progress = len(trial_dirs) > 1 and sys.stderr.isatty()
    # Read and analyse everything first, so that bad input writes nothing at all.
    results = []
    for d in tqdm(trial_dirs, desc="rcbht analyze", unit="trial", disable=not progress):
        try:
            trial = read_trial(d, arm=args.arm)
            results.append(analyze(trial, profile))
        except (TrialFormatError, FileNotFoundError, AnalysisError) as exc:
            raise CommandError(str(exc)) from None
    out_root = Path(args.out)
    outs = []
    for tax in tqdm(results, desc="writing", unit="trial", disable=not progress):
        outs.append(write_taxonomy(tax, out_root / tax.trial.name, plot=args.plot))
    summaries = [_summary(tax, out) for tax, out in zip(results, outs, strict=True)]
    if not args.json:
        for tax, out in zip(results, outs, strict=True):
            print(_format_trial_report(tax))
            print(f"  written: {out}")
    else:
        json.dump(summaries if len(summaries) > 1 else summaries[0], sys.stdout, indent=1)
        sys.stdout.write("\n")
    return 0


def _add_analyze(sub: argparse._SubParsersAction) -> None:
    from .profiles import DEFAULT_PROFILE, profile_names

    p = sub.add_parser(
        "analyze", help="run the taxonomy on trial folders and write the original's files",
        description="Run all RCBHT layers on each trial folder (a folder holding R_Torques.dat "
        "or Torques.dat and R_State.dat/State.dat; a folder of trial folders is searched) and "
        "write, per trial, OUT/<trial>/{Segments,Composites,llBehaviors,hlBehaviors}/ in the "
        "original's formats plus rcbht.json with every layer; prints per axis and per state "
        "the LLB sequence.")
    p.add_argument("trial_dirs", nargs="+", metavar="TRIAL_DIR")
    p.add_argument("--out", default="rcbht_out",
                   help="output folder; one sub-folder per trial (default: ./rcbht_out)")
    p.add_argument("--profile", default=DEFAULT_PROFILE,
                   help=f"parameter profile: {', '.join(profile_names())} "
                   f"(default {DEFAULT_PROFILE})")
    p.add_argument("--plot", action="store_true",
                   help="also write rcbht.png (signals, segments, MC and LLB labels, states)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary (HLB, verdict, LLBs) instead of the text report")
    p.add_argument("--arm", choices=("R", "L"), default="R",
                   help="arm to analyse (L reads L_Torques.dat; default R)")
    p.set_defaults(func=_cmd_analyze)


# ------------------------------------------------------------------------------------------
# rcbht train | verify | evaluate (pRCBHT, issue 12; implemented in rcbht.prcbht_cli)


def _add_train(sub: argparse._SubParsersAction) -> None:
    from .prcbht_cli import add_train

    add_train(sub)


def _add_verify(sub: argparse._SubParsersAction) -> None:
    from .prcbht_cli import add_verify

    add_verify(sub)


def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    from .prcbht_cli import add_evaluate

    add_evaluate(sub)


def _add_replay(sub: argparse._SubParsersAction) -> None:
    from .replay_cli import add_replay

    add_replay(sub)


def _add_diagnose_train(sub: argparse._SubParsersAction) -> None:
    from .diagnosis_cli import add_diagnose_train

    add_diagnose_train(sub)


def _add_diagnose(sub: argparse._SubParsersAction) -> None:
    from .diagnosis_cli import add_diagnose

    add_diagnose(sub)


# ------------------------------------------------------------------------------------------

SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_analyze,
    _add_train,
    _add_verify,
    _add_evaluate,
    _add_replay,
    _add_diagnose_train,
    _add_diagnose,
]
"""Registration functions, one per subcommand (add yours here)."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit code 2 (its subcommands'
    parsers are of the same class)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rcbht",
        description="Relative-Change-Based Hierarchical Taxonomy of force-torque logs")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for register in SUBCOMMANDS:
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CommandError as exc:
        print(f"rcbht {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # e.g. `rcbht analyze ... | head`: the work is done, stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
