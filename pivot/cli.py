"""``snapsense``: the simulation side's command line (thin over :mod:`pivot.trial`).

    snapsense run [--out DIR] [--dx M] [--dy M] [--dyaw RAD] [--seed N] [--profile P]
                  [--gui] [--video] [--json]
    snapsense sweep --out DIR --n N ...          (see ``snapsense sweep --help``)

``snapsense run`` with no argument runs one nominal trial headless, writes
``runs/<UTC timestamp>/`` (the lab's log files, ``trial.json`` and ``wrench_states.png``),
prints a one-screen summary and exits 0 (also when the assembly fails: the ground truth is
the result, not an error). Bad arguments print one line and exit 2.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
from pathlib import Path

EXIT_OK, EXIT_ERROR, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _finite(name: str):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return v

    return parse


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"seed must be >= 0, got {v}")
    return v


def add_recover_arguments(parser: argparse.ArgumentParser) -> None:
    """--recover and its options (run and sweep)."""
    parser.add_argument("--recover", action="store_true",
                        help="in-loop recovery: on a sensed failure enter the Recover state "
                        "(back off, diagnose the wrench log, correct the approach target, "
                        "retry from Approach) in the same run; trial.json records every "
                        "attempt (pivot.recovery)")
    parser.add_argument("--max-retries", type=int, default=2, metavar="N",
                        help="with --recover: at most N retries (default 2)")
    parser.add_argument("--diagnoser", type=Path, metavar="M",
                        help="with --recover: diagnoser JSON (default: the bundled one)")
    parser.add_argument("--min-confidence", type=_finite("--min-confidence"), default=0.5,
                        metavar="C", help="with --recover: abort (no retry) below this "
                        "diagnosis confidence (default 0.5)")
    parser.add_argument("--recover-verifier", type=Path, metavar="M",
                        help="with --recover: a SnapVerifier or pRCBHT JSON that judges each "
                        "attempt at the end of Mating; a failure verdict (P(success) < 0.05) "
                        "enters Recover (default: none, only the automaton's timeouts)")


def recovery_from_args(args: argparse.Namespace, prog: str):
    """(InLoopRecovery or None, error line or None) from the --recover options."""
    if not getattr(args, "recover", False):
        return None, None
    from pivot.recovery import build_recovery

    try:
        return build_recovery(args.max_retries, args.diagnoser, args.min_confidence,
                              args.recover_verifier), None
    except (ValueError, FileNotFoundError) as exc:
        return None, f"{prog}: error: {exc}"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="snapsense", description="Sensed snap assembly on a simulated HIRO.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    run = sub.add_parser("run", help="run one Pivot Approach trial (default: nominal, headless)")
    run.add_argument("--out", type=Path, metavar="DIR",
                     help="trial folder to write (default runs/<UTC timestamp>)")
    run.add_argument("--dx", type=_finite("--dx"), default=0.0, metavar="M",
                     help="approach-target offset along world x, m (default 0)")
    run.add_argument("--dy", type=_finite("--dy"), default=0.0, metavar="M",
                     help="approach-target offset along world y, m (default 0)")
    run.add_argument("--dyaw", type=_finite("--dyaw"), default=0.0, metavar="RAD",
                     help="approach-target yaw about the vertical, rad (default 0)")
    run.add_argument("--seed", type=_seed, default=0, help="seed (default 0)")
    run.add_argument("--profile", default="paper",
                     help="parameter profile: paper (default), code-2016, or paper-pull-test "
                     "(paper plus a retention check in Mating)")
    run.add_argument("--gui", action="store_true", help="show the PyBullet GUI")
    run.add_argument("--video", action="store_true", help="also write run.gif (slower)")
    run.add_argument("--json", action="store_true", help="print the summary as JSON")
    run.add_argument("--online", action="store_true",
                     help="run the online pRCBHT verifier in the loop: print its verdict when "
                          "it changes, write R_Verdict.dat (one line per control period)")
    add_recover_arguments(run)
    run.add_argument("--online-abort", choices=("Rotation", "Snap", "Mating", "any"),
                     metavar="STATE", help="with --online: abort the trial as soon as the "
                     "verifier says STATE (Rotation, Snap, Mating or any) failed (with "
                     "--recover: enter Recover instead)")
    run.add_argument("--online-max-belief", type=_finite("--online-max-belief"), default=None,
                     metavar="B", help="with --online-abort: only when the failing state's "
                     "HLB belief is at most B (default: any failing verdict)")
    try:
        from pivot.sweep import add_sweep_arguments

        sweep = sub.add_parser("sweep", help="many trials with deviations, resumable")
        add_sweep_arguments(sweep)
    except ImportError:  # pragma: no cover - sweep module absent
        pass
    from pivot.report import add_report_arguments

    add_report_arguments(sub.add_parser("report", help="train and test the verifier on a sweep"))
    return parser


def _validate_run(args: argparse.Namespace) -> str | None:
    """A one-line message for invalid run options, else None (nothing is written on error)."""
    from pivot.deviations import Deviation
    from pivot.profiles import get_profile

    try:
        get_profile(args.profile)
    except ValueError as exc:
        return f"--profile: {exc}"
    try:
        Deviation(args.dx, args.dy, args.dyaw)
    except ValueError as exc:
        return f"deviation: {exc}"
    if args.online_max_belief is not None:
        if args.online_abort is None:
            return "--online-max-belief: needs --online-abort STATE"
        if not 0.0 <= args.online_max_belief <= 1.0:
            return f"--online-max-belief: a belief within [0, 1], got {args.online_max_belief:g}"
    if args.out is not None and args.out.exists():
        return f"--out {args.out}: exists already (choose a new folder)"
    return None


#: SnapVerifier of runs with Mating's retention check: trained on our 600-trial
#: ``paper-pull-test`` sweep, reading the Mating window only (docs/accuracy.md, issue 7).
PULL_TEST_VERIFIER = Path(__file__).resolve().parent / "models" / "verifier_pull_test.json"
PULL_TEST_VERIFIER_COMMAND = (
    "snapsense sweep --out sweeps/s600p --n 600 --random --dx-range -0.002 0.002 "
    "--dy-range -0.002 0.002 --dyaw-range -0.008 0.008 --seed 17 --workers 2 "
    "--profile paper-pull-test && rcbht train --model-type verifier sweeps/s600p "
    "--feature-states Mating --out pivot/models/verifier_pull_test.json")


def _verifier_verdict(folder: Path, pull_test: bool = False) -> dict:
    """A SnapVerifier's verdict on a written trial folder; a verifier problem is reported, it
    never fails the run. Runs with the retention check get :data:`PULL_TEST_VERIFIER`, the
    others the bundled verifier of `rcbht verify` (issue 13: the authors' trials)."""
    from rcbht.verifier import SnapVerifier
    from rcbht.verifier_cli import bundled_verifier_path

    path = PULL_TEST_VERIFIER if pull_test else bundled_verifier_path()
    try:
        verdict = SnapVerifier.load(path).verify([folder])[0]
    except Exception as exc:  # noqa: BLE001 - a verifier problem must not fail the run
        return {"error": f"{type(exc).__name__}: {exc}"}
    verdict["model"] = path.name
    return verdict


def format_summary(summary: dict, verifier: dict | None) -> str:
    lines = [
        f"snapsense run: profile {summary['profile']}, seed {summary['seed']}, deviation "
        f"dx={summary['deviation']['dx_m']:g} m dy={summary['deviation']['dy_m']:g} m "
        f"dyaw={summary['deviation']['dyaw_rad']:g} rad",
        "state start times (s):  "
        + "  ".join(f"{n} {t:.3f}" for n, t in summary["state_times_s"].items()),
        "peak |wrench| in W:     "
        + "  ".join(
            f"{k} {v:.2f} {'N' if k.startswith('F') else 'N m'}"
            for k, v in summary["peak_abs_wrench_W"].items()
        ),
        f"end: {summary['end_reason']} at {summary['duration_s']:.3f} s"
        + (f"  (ABORT: {summary['abort_reason']})" if summary["abort_reason"] else ""),
        f"hooks engaged: {summary['hooks_engaged']}",
        f"outcome (simulator ground truth): {summary['outcome'].upper()}"
        + (f", failed in {summary['failed_state']}" if summary["failed_state"] else ""),
    ]
    if verifier is not None:
        if "error" in verifier:
            lines.append(f"verifier (SnapVerifier): unavailable ({verifier['error']})")
        else:
            v = verifier.get("verdict")
            fs = verifier.get("failed_state")
            tail = f", failed in {fs}" if fs else ""
            agree = "  [agrees]" if v == summary["outcome"] else "  [disagrees]"
            lines.append(f"verifier (SnapVerifier, {verifier.get('model', 'bundled')}): "
                         f"{str(v).upper()}{tail}{agree}")
    rec = summary.get("recovery")
    if rec is not None:
        for a in rec["attempts"]:
            c = a["correction"]
            lines.append(
                f"attempt {a['attempt']} at {a['t_start_s']:.3f} s: correction "
                f"dx={c['dx_m'] * 1000:+.2f} mm dy={c['dy_m'] * 1000:+.2f} mm "
                f"dyaw={c['dyaw_rad']:+.3f} rad; "
                + (f"failure sensed at {a['t_failure_s']:.3f} s ({a['failure_sensed']}), "
                   f"{a['decision']}: {a['reason']}" if a["failure_sensed"] else
                   "no failure sensed"))
        lines.append(f"recovery: {rec['n_attempts']} attempt(s), {rec['n_retries']} "
                     f"retries; R_State.dat = the last attempt's states")
    online = summary.get("online")
    if online is not None:
        if "error" in online:
            lines.append(f"online verifier: unavailable ({online['error']})")
        else:
            line = f"online verifier: {online['verdict'].upper()}"
            if online["failed_state"]:
                line += f", failed in {online['failed_state']}"
            if online["first_failing_s"] is not None:
                line += (f"; first 'failing' ({online['first_failing_state']}) at "
                         f"{online['first_failing_s']:.3f} s, {online['lead_time_s']:.3f} s "
                         "before the end")
            lines.append(line + "  (R_Verdict.dat)")
    lines.append(f"logs: {summary['folder']}  ({summary['wall_s']:.1f} s wall)")
    return "\n".join(lines)


def _online_summary(hook, result) -> dict:
    """Final online verdict (= batch on the written folder), first 'failing' and lead time."""
    try:
        final = hook.finish()
    except Exception as exc:  # noqa: BLE001 - a verifier problem must not fail the run
        return {"error": f"{type(exc).__name__}: {exc}"}
    if result.folder is not None:
        hook.write(result.folder)
    first = hook.first_failing()
    return {"verdict": final["verdict"], "failed_state": final["failed_state"],
            "first_failing_s": None if first is None else first.t_s,
            "first_failing_state": None if first is None else first.state,
            "lead_time_s": None if first is None else round(result.duration_s - first.t_s, 3),
            "rejected_samples": len(hook.rejected),
            "changes": [[c.t_s, c.status, c.state] for c in hook.changes]}


def run_command(args: argparse.Namespace) -> int:
    problem = _validate_run(args)
    if problem:
        print(f"snapsense run: error: {problem}", file=sys.stderr)
        return EXIT_USAGE
    from pivot.trial import TrialConfig, run_trial

    out = args.out
    if out is None:
        stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
        out = Path("runs") / stamp
        n = 1
        while out.exists():
            n += 1
            out = Path("runs") / f"{stamp}-{n}"
    config = TrialConfig(
        out_dir=out, dx=args.dx, dy=args.dy, dyaw=args.dyaw, seed=args.seed,
        profile=args.profile, plot=True, gui=args.gui,
        gif_path=(out / "run.gif") if args.video else None,
    )
    recovery, problem = recovery_from_args(args, "snapsense run")
    if problem:
        print(problem, file=sys.stderr)
        return EXIT_USAGE
    hook, guards = None, []
    if args.online or args.online_abort:
        from pivot.automaton import Guard
        from pivot.online_hook import OnlineHook, VerifierSaysFailed

        hook = OnlineHook(stream=None if args.json else sys.stdout)
        if args.online_abort:
            state = None if args.online_abort == "any" else args.online_abort
            guards.append(Guard(VerifierSaysFailed(hook, state, args.online_max_belief),
                                f"online verifier: {args.online_abort} failed",
                                target="Recover" if recovery is not None else "Abort"))
    result = run_trial(config, observers=[hook] if hook else (), guards=guards,
                       recovery=recovery)
    summary = result.summary()
    if hook is not None:
        summary["online"] = _online_summary(hook, result)
    verifier = (_verifier_verdict(result.folder, result.profile.mating_pull_test_m > 0)
                if result.folder else None)
    if verifier is not None:
        summary["verifier"] = verifier
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(format_summary(summary, verifier))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_usage(sys.stderr)
        print("snapsense: error: a command is needed (run, sweep, report)", file=sys.stderr)
        return EXIT_USAGE
    if args.command == "run":
        return run_command(args)
    if args.command == "sweep":
        from pivot.sweep import sweep_command

        return sweep_command(args)
    if args.command == "report":
        from pivot.report import report_command

        return report_command(args)
    return EXIT_USAGE  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
