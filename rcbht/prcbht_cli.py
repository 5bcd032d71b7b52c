"""``rcbht train | verify | evaluate``: the pRCBHT subcommands (registered in :mod:`rcbht.cli`).

Each command is thin over :class:`rcbht.prcbht.PRCBHT` and :mod:`rcbht.evaluation`; bad input is
one line on stderr and exit code 2 (raised as :class:`rcbht.cli.CommandError`), nothing written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rcbht.cli import CommandError, find_trial_dirs
from rcbht.prcbht import BUNDLED_MODEL, bundled_model_path  # noqa: F401 - re-exported

BUNDLED_COMMAND = ("rcbht train ../shared/data/hiro_sim --profile shipped-2012 "
                   "--source SIM_HIRO_ONE_SA_SUCCESS --successes 7 "
                   "--out rcbht/models/prcbht_default.json")




def _labels(args, dirs: list[Path]):
    from rcbht.evaluation import EvaluationError, discover_manifests, read_labels

    paths = args.labels or discover_manifests(dirs)
    try:
        return read_labels(paths)
    except EvaluationError as exc:
        raise CommandError(str(exc)) from None


def _progress(items, desc: str):
    from tqdm import tqdm

    return tqdm(items, desc=desc, unit="trial", disable=not sys.stderr.isatty())


def _load_llb_trial(d: Path, taxonomy_profile: str, llb_source: str):
    from rcbht.prcbht import to_llb_trial

    try:
        return to_llb_trial(d, taxonomy_profile, llb_source)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        raise CommandError(str(exc).splitlines()[0] if str(exc) else f"{d}: {type(exc).__name__}")\
            from None


def _overrides(args) -> dict:
    return {k: v for k, v in (("filter", args.filter), ("key_table", args.key_table),
                              ("window", args.window), ("statistic", args.statistic),
                              ("align", args.align), ("tables", args.tables),
                              ("mating_cap_s", args.mating_cap)) if v is not None}


def _add_setting_options(p: argparse.ArgumentParser) -> None:
    from rcbht.prcbht_settings import DEFAULT_PROFILE, PROFILES

    p.add_argument("--profile", default=DEFAULT_PROFILE,
                   help=f"pRCBHT profile: {', '.join(PROFILES)} (default {DEFAULT_PROFILE})")
    p.add_argument("--filter", choices=("code", "paper"), help="override the filter variant")
    p.add_argument("--key-table", choices=("code", "paper"), help="override the key table")
    p.add_argument("--window", type=int, help="override the SVL window L [samples]")
    p.add_argument("--statistic", choices=("mean", "max"), help="override the SVL statistic")
    p.add_argument("--align", choices=("per_state_end", "per_state", "truncate_global"),
                   help="override the threshold alignment")
    p.add_argument("--tables", choices=("train", "shipped"),
                   help="override the table source (train = spec §7.2, shipped = Appendix D)")
    p.add_argument("--mating-cap", type=float, help="Mating window cap [s] (default 2)")


def _add_source_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--llb-source", choices=("taxonomy", "octave"), default="taxonomy",
                   help="where the LLBs come from: our taxonomy (default) or the trial's "
                   "rcbht_octave/ oracle dump (authors' data only)")


# ------------------------------------------------------------------------------------------
# rcbht train

def cmd_train(args: argparse.Namespace) -> int:
    from rcbht.evaluation import EvalTrial, pick_training
    from rcbht.prcbht import PRCBHT
    from rcbht.svl import PAPER_THRESHOLDS, SVLError
    from rcbht.training import TrainingError

    if getattr(args, "model_type", "prcbht") == "verifier":
        from rcbht.verifier_cli import cmd_train_verifier

        return cmd_train_verifier(args)
    dirs = find_trial_dirs(args.trial_dirs)
    labels = _labels(args, dirs)
    try:
        model = PRCBHT(args.profile, llb_source=args.llb_source, **_overrides(args))
    except ValueError as exc:
        raise CommandError(f"--profile/settings: {exc}") from None
    from rcbht.evaluation import _state_count

    cands = [EvalTrial(d.name, d, labels.get(d.name), _state_count(d), None) for d in dirs]
    chosen = pick_training(cands, args.successes, args.failures, args.source)
    if not chosen:
        raise CommandError("no usable training trial (labelled successes with four state times)")
    tax = model._settings().taxonomy_profile
    trials = [_load_llb_trial(t.path, tax, args.llb_source)
              for t in _progress(chosen, "rcbht train")]
    y = [t.label.success if t.label else True for t in chosen]
    try:
        model.fit(trials, y)
    except (TrainingError, SVLError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    out = model.save(args.out)
    th = model.thresholds_
    summary = {"model": str(out), "profile": args.profile,
               "n_trials": model.training_["n_trials"],
               "n_successes": model.training_["n_successes"], "thresholds": th,
               "paper_thresholds": PAPER_THRESHOLDS,
               "manifest_sha256": model.training_["manifest_sha256"]}
    if model.cv_results_:
        summary["cv_chosen"] = model.cv_results_["chosen"]
        summary["cv_score"] = model.cv_results_["best_score"]
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"trained {args.profile} on {summary['n_successes']} successes "
              f"({summary['n_trials']} trials): thresholds "
              + ", ".join(f"{s} {th[s]:.3f}" for s in th) + f"; written {out}")
    return 0


def add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train", help="fit a pRCBHT model (tables and SVL thresholds) on trial folders",
        description="Fit the probabilistic RCBHT on the successful trials among TRIAL_DIR "
        "(labels from --labels or a manifest.csv beside the trials; unlabelled trials count as "
        "successes) and write the model as JSON. The cv profile also uses labelled failures "
        f"to choose its setting. Bundled model: {BUNDLED_COMMAND}")
    p.add_argument("trial_dirs", nargs="+", metavar="TRIAL_DIR")
    p.add_argument("--out", required=True, help="model JSON to write")
    p.add_argument("--labels", nargs="+", help="manifest CSV(s) with trial_id,label")
    p.add_argument("--successes", type=int, default=None,
                   help="train on the first N labelled successes with four state times "
                   "(by trial id); default: every success")
    p.add_argument("--failures", type=int, default=0,
                   help="also take N labelled failures (by hash of the trial id; cv only)")
    p.add_argument("--source", help="take the successes only from this manifest source "
                   "(e.g. SIM_HIRO_ONE_SA_SUCCESS)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--model-type", choices=("prcbht", "verifier"), default="prcbht",
                   help="prcbht (default, this issue's model) or verifier (SnapVerifier, "
                   "rcbht.verifier_cli)")
    from rcbht.verifier_cli import add_verifier_train_options

    add_verifier_train_options(p)
    _add_setting_options(p)
    _add_source_option(p)
    p.set_defaults(func=cmd_train)


# ------------------------------------------------------------------------------------------
# rcbht verify

def _format_verdict(v: dict) -> str:
    head = f"{v['trial']}: {v['verdict']}"
    if v["failed_state"]:
        head += f" (failed state {v['failed_state']})"
    parts = []
    for s in ("Rotation", "Snap", "Mating"):
        b = v["beliefs"][s]
        parts.append(f"{s} {b['belief']:.3f} vs θ {b['threshold']:.3f} [{b['status']}]")
    return head + "\n  " + "; ".join(parts) + f"; SVL level {v['beliefs']['svl_level']:.2f}"


def cmd_verify(args: argparse.Namespace) -> int:
    from rcbht.plot_beliefs import plot_hlb_beliefs, plot_llb_beliefs
    from rcbht.prcbht import PRCBHT, ModelError
    from rcbht.verifier_cli import default_model_path

    # default: the bundled SnapVerifier (it beats the pRCBHT in `rcbht evaluate --protocol`,
    # docs/accuracy.md), else the bundled pRCBHT
    model_path = Path(args.model) if args.model else default_model_path(bundled_model_path())
    if not model_path.is_file():
        raise CommandError(f"{model_path}: no model file" + ("" if args.model else
                            f" (build the bundled one with: {BUNDLED_COMMAND}, or give --model)"))
    from rcbht.verifier_cli import cmd_verify_verifier, is_verifier_model

    if is_verifier_model(model_path):
        return cmd_verify_verifier(args, model_path)
    try:
        model = PRCBHT.load(model_path)
    except ModelError as exc:
        raise CommandError(str(exc)) from None
    if args.llb_source:
        model.llb_source = args.llb_source
    dirs = find_trial_dirs(args.trial_dirs)
    tax = model.settings_.taxonomy_profile
    traces = [model.trace(_load_llb_trial(d, tax, model.llb_source))
              for d in _progress(dirs, "rcbht verify")]
    results = []
    for tr in traces:
        out = model.judge(tr)
        if args.plot:
            pdir = Path(args.plot_dir)
            out["plots"] = [
                str(plot_llb_beliefs(tr, pdir / f"{tr.trial}_llb_beliefs.png")),
                str(plot_hlb_beliefs(tr, model.thresholds_, model.settings_.window,
                                     pdir / f"{tr.trial}_hlb_beliefs.png", out))]
        results.append(out)
        if not args.json:
            print(_format_verdict(out))
            for p in out.get("plots", []):
                print(f"  plot: {p}")
    if args.json:
        print(json.dumps(results if len(results) > 1 else results[0], indent=1,
                         allow_nan=False))
    return 0


def add_verify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify", help="pRCBHT verdict per trial: success/failure, failed state, beliefs",
        description="Judge each trial folder with a pRCBHT model (default: the bundled "
        f"{BUNDLED_MODEL}): verdict, failed state and per-state beliefs against the SVL "
        "thresholds.")
    p.add_argument("trial_dirs", nargs="+", metavar="TRIAL_DIR")
    p.add_argument("--model", help="model JSON, pRCBHT or SnapVerifier (default: the bundled "
                   f"SnapVerifier rcbht/models/verifier_default.json, else rcbht/{BUNDLED_MODEL})")
    p.add_argument("--json", action="store_true", help="print JSON verdicts")
    p.add_argument("--plot", action="store_true",
                   help="write Fig. 6/7-like PNGs (LLB beliefs; HLB beliefs with thresholds)")
    p.add_argument("--plot-dir", default="rcbht_verify", help="folder for --plot PNGs")
    p.add_argument("--llb-source", choices=("taxonomy", "octave"), default=None,
                   help="where the LLBs come from (default: the model's, normally taxonomy)")
    p.add_argument("--explain", action="store_true",
                   help="(verifier models) list the features that drove each verdict")
    p.add_argument("--top", type=int, default=8, help="(verifier models) features to list")
    p.set_defaults(func=cmd_verify)


# ------------------------------------------------------------------------------------------
# rcbht evaluate

def cmd_evaluate(args: argparse.Namespace) -> int:
    from rcbht.evaluation import EvaluationError, evaluate, plot_confusion, report_markdown
    from rcbht.prcbht_settings import PROFILES
    from rcbht.svl import SVLError
    from rcbht.training import TrainingError

    if getattr(args, "protocol", False):
        from rcbht.verifier_cli import cmd_evaluate_protocol

        return cmd_evaluate_protocol(args)
    if not args.train or not args.test:
        raise CommandError("--train and --test are required (unless --protocol)")
    for prof in args.profile:
        if prof not in PROFILES:
            raise CommandError(f"--profile: unknown profile {prof!r}; choose from "
                                f"{', '.join(PROFILES)}")
    train = find_trial_dirs(args.train)
    test = find_trial_dirs(args.test)
    labels = _labels(args, list(train) + list(test))
    try:
        report = evaluate(train, test, labels, args.profile, args.train_successes,
                          args.train_failures, args.llb_source, args.train_source,
                          progress=lambda xs: _progress(xs, "rcbht evaluate"))
    except (EvaluationError, TrainingError, SVLError) as exc:
        raise CommandError(str(exc)) from None
    md = report_markdown(report)
    print(md)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.md.tmp").write_text(md)
        (out / "report.md.tmp").replace(out / "report.md")
        (out / "report.json.tmp").write_text(json.dumps(report.to_json(), indent=1))
        (out / "report.json.tmp").replace(out / "report.json")
        plot_confusion(report, out / "confusion.png")
        print(f"written: {out / 'report.md'}, {out / 'report.json'}, {out / 'confusion.png'}")
    return 0


def add_evaluate(sub: argparse._SubParsersAction) -> None:
    from rcbht.prcbht_settings import PROFILES

    p = sub.add_parser(
        "evaluate", help="accuracy of the pRCBHT profiles and baselines on labelled trials",
        description="Train each profile on a deterministic subset of --train (the first N "
        "labelled successes with four state times, by trial id) and judge every other --test "
        "trial: accuracy, balanced accuracy, confusion matrix, per source, the trials whose "
        "state count misleads, beside the baselines (state file has four / at least four "
        "times, the original's rule verdict, our rule verdict, and, as a warning only, "
        "recording longer than 20 s).")
    p.add_argument("--train", nargs="+", metavar="DIR", help="training trial folders")
    p.add_argument("--test", nargs="+", metavar="DIR", help="test trial folders")
    p.add_argument("--labels", nargs="+", help="manifest CSV(s) (default: manifest.csv beside "
                   "the trial folders)")
    p.add_argument("--profile", nargs="+", default=list(PROFILES),
                   help=f"profiles to evaluate (default: all of {', '.join(PROFILES)})")
    p.add_argument("--train-successes", type=int, default=7,
                   help="successes in the training subset (default 7, as in the paper)")
    p.add_argument("--train-failures", type=int, default=0,
                   help="failures in the training subset (used by the cv profile only; "
                   "excluded from the test set for every method)")
    p.add_argument("--train-source", help="take the training successes only from this "
                   "manifest source (e.g. SIM_HIRO_ONE_SA_SUCCESS)")
    p.add_argument("--out", help="folder for report.md, report.json and confusion.png")
    _add_source_option(p)
    from rcbht.verifier_cli import add_protocol_options

    add_protocol_options(p)
    p.set_defaults(func=cmd_evaluate)


SUBCOMMANDS = (add_train, add_verify, add_evaluate)
