"""The SnapVerifier parts of ``rcbht train | verify | evaluate`` (hooked into the pRCBHT
subcommands of :mod:`rcbht.prcbht_cli`): ``train --model-type verifier``, ``verify`` with a
verifier model (``--explain``), ``evaluate --protocol``.

Bad input is one line on stderr and exit code 2 (:class:`rcbht.cli.CommandError`), nothing
written.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from importlib import resources
from pathlib import Path

from rcbht.cli import CommandError, find_trial_dirs

BUNDLED_VERIFIER = "models/verifier_default.json"
BUNDLED_VERIFIER_COMMAND = (
    "rcbht train --model-type verifier ../shared/data/hiro_sim ../shared/data/real_hiro "
    "--out rcbht/models/verifier_default.json")



def bundled_verifier_path() -> Path:
    return Path(str(resources.files("rcbht").joinpath(BUNDLED_VERIFIER)))


def default_model_path(prcbht_bundled: Path) -> Path:
    """The model `rcbht verify` uses without --model: the bundled SnapVerifier if shipped."""
    path = bundled_verifier_path()
    return path if path.is_file() else prcbht_bundled


def is_verifier_model(path: Path) -> bool:
    """True if `path` is a SnapVerifier JSON file (by its `format` field)."""
    from rcbht.verifier import FORMAT_NAME

    try:
        with open(path) as fh:
            head = json.load(fh)
    except (OSError, json.JSONDecodeError):
        return False
    return isinstance(head, dict) and head.get("format") == FORMAT_NAME



def _groups_for(dirs: list[Path]) -> list[int]:
    """Alias / near-duplicate groups from the manifests beside the trials (protocol rules)."""
    from rcbht.protocol import load_manifest

    group_of: dict[str, int] = {}
    offset = 0
    for manifest in sorted({d.resolve().parent / "manifest.csv" for d in dirs}):
        header: list[str] = []
        with contextlib.suppress(OSError):
            header = manifest.read_text().split("\n", 1)[0].split(",")
        # a sweep's manifest (outcome, no label/alias columns) has no groups to read
        if manifest.is_file() and "label" in header:
            rows = load_manifest(manifest, manifest.parent.name)
            for r in rows:
                group_of[r.trial_id] = offset + r.group
            offset += len(rows) + 1
    out = []
    for d in dirs:
        if d.name not in group_of:
            offset += 1
            group_of[d.name] = offset
        out.append(group_of[d.name])
    return out


def _matrices(dirs: list[Path], profile: str | None, desc: str):
    from tqdm import tqdm

    from rcbht.taxonomy import AnalysisError
    from rcbht.trial import TrialFormatError
    from rcbht.verifier import trial_matrices

    mats, skipped = [], []
    for d in tqdm(dirs, desc=desc, unit="trial", disable=not sys.stderr.isatty()):
        try:
            mats.append(trial_matrices(d, profile))
        except (TrialFormatError, FileNotFoundError, AnalysisError) as exc:
            skipped.append((d, str(exc).splitlines()[0]))
            mats.append(None)
    return mats, skipped


def add_verifier_train_options(p: argparse.ArgumentParser) -> None:
    """Options of ``rcbht train --model-type verifier``."""
    p.add_argument("--verifier-model", default="auto",
                   choices=("auto", "logistic_regression", "gradient_boosting"),
                   help="(verifier) model family; auto = chosen by grouped inner CV")
    p.add_argument("--no-state-features", action="store_true",
                   help="(verifier) drop the state-file feature group (leak control)")
    p.add_argument("--seed", type=int, default=0, help="(verifier) random seed (folds, trees)")
    p.add_argument("--calibration", default="platt", choices=("platt", "isotonic", "auto"),
                   help="(verifier) probability calibration of the out-of-fold scores "
                   "(default platt; auto = the lower held-out Brier of platt and isotonic)")
    p.add_argument("--feature-states", nargs="+", default=None, metavar="STATE",
                   choices=("Approach", "Rotation", "Snap", "Mating"),
                   help="(verifier) read only these states' window features (default: all "
                   "four; e.g. Mating for sweeps run with the retention check)")


def _failed_states_for(labels: dict, names: list[str]) -> list[str | None] | None:
    """The labels' failed states (from an optional ``failed_state`` column), or None when no
    trial has one (the verifier then names the failed state by its rule)."""
    states = [labels[n].failed_state for n in names]
    return states if any(states) else None


def cmd_train_verifier(args: argparse.Namespace) -> int:
    """``rcbht train --model-type verifier TRIAL_DIR... [--labels CSV] --out MODEL.json``."""
    from rcbht.evaluation import EvaluationError, discover_manifests, read_labels
    from rcbht.verifier import SnapVerifier

    dirs = find_trial_dirs(args.trial_dirs)
    paths = args.labels or discover_manifests(dirs)
    if not paths:
        raise CommandError("--labels: the verifier needs labels (a CSV with columns "
                           "trial_id,label; none given and no manifest.csv beside the trial "
                           "folders)")
    try:
        labels = read_labels(paths)
    except EvaluationError as exc:
        raise CommandError(str(exc)) from None
    missing = [d.name for d in dirs if d.name not in labels]
    if missing:
        raise CommandError(f"--labels: no label for trial {missing[0]!r} "
                            f"({len(missing)} unlabelled)")
    mats, skipped = _matrices(dirs, None, "rcbht train")
    keep = [i for i, m in enumerate(mats) if m is not None]
    for d, why in skipped:
        print(f"rcbht train: skipped unreadable trial {d}: {why}", file=sys.stderr)
    groups = _groups_for(dirs)
    model = SnapVerifier(model_type=getattr(args, "verifier_model", "auto"),
                         use_state_features=not getattr(args, "no_state_features", False),
                         random_state=getattr(args, "seed", 0),
                         calibration=getattr(args, "calibration", "platt"),
                         feature_states=getattr(args, "feature_states", None))
    try:
        model.fit([mats[i] for i in keep],
                  ["success" if labels[dirs[i].name].success else "failure" for i in keep],
                  [groups[i] for i in keep],
                  failed_states=_failed_states_for(labels, [dirs[i].name for i in keep]))
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    model.meta_ = {"trained_on": sorted(dirs[i].name for i in keep),
                   "skipped": [str(d.name) for d, _ in skipped],
                   "command": " ".join(["rcbht", *sys.argv[1:]])}
    out = model.save(args.out)
    summary = {"model": str(out), "model_type": "verifier", "chosen": model.candidate_,
               "n_trials": model.n_train_, **model.class_counts_,
               "selection": model.selection_}
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"trained SnapVerifier ({model.candidate_}) on {model.n_train_} trials "
              f"({model.class_counts_['success']} successes, "
              f"{model.class_counts_['failure']} failures); written {out}")
    return 0


def cmd_verify_verifier(args: argparse.Namespace, model_path: Path) -> int:
    """``rcbht verify`` with a SnapVerifier model (``--explain`` adds top features)."""
    from rcbht.verifier import ModelFormatError, SnapVerifier
    from rcbht.verifier_plot import plot_verdict

    try:
        model = SnapVerifier.load(model_path)
    except ModelFormatError as exc:
        raise CommandError(str(exc)) from None
    dirs = find_trial_dirs(args.trial_dirs)
    mats, skipped = _matrices(dirs, model.profile, "rcbht verify")
    if skipped:
        d, why = skipped[0]
        raise CommandError(why if str(d) in why else f"{d}: {why}")
    explain = getattr(args, "explain", False)
    top_k = int(getattr(args, "top", 8) or 8) if (explain or args.plot) else 0
    results = model.verify(mats, top_k=top_k)
    for res in results:
        if args.plot:
            res["plots"] = [str(plot_verdict(
                res, Path(args.plot_dir) / f"{res['trial']}_verifier.png"))]
        if not explain and "top_features" in res:
            res.pop("top_features")
    if args.json:
        print(json.dumps(results if len(results) > 1 else results[0], indent=1,
                         allow_nan=False))
        return 0
    for res in results:
        head = f"{res['trial']}: {res['verdict']} (P(success) {res['p_success']:.3f})"
        if res["failed_state"]:
            head += f", failed state {res['failed_state']}"
        print(head)
        print("  P(success | states so far): " + "; ".join(
            f"{s} {b:.3f}" for s, b in res["beliefs"].items()))
        for f in res.get("top_features", []):
            print(f"  {f['contribution']:+.3f}  {f['feature']} = {f['value']:.4g}")
        for p in res.get("plots", []):
            print(f"  plot: {p}")
    return 0


def add_protocol_options(p: argparse.ArgumentParser) -> None:
    """Options of ``rcbht evaluate --protocol``."""
    p.add_argument("--protocol", action="store_true",
                   help="run the SnapVerifier's leak-controlled protocol on the shared splits "
                   "(nested grouped CV, cross-domain, leak controls, baselines, pRCBHT)")
    p.add_argument("--shared", help="shared data folder (default: $SNAPSENSE_SHARED or "
                   "../shared)")
    p.add_argument("--splits", nargs="+", default=None, help="splits (default: both)")
    p.add_argument("--sweep", nargs="*", default=[], metavar="DIR",
                   help="(d) folders of our own simulated trials with a manifest.csv")
    p.add_argument("--matrices", choices=("taxonomy", "oracle"), default="taxonomy",
                   help="taxonomy source for --protocol (default: our taxonomy)")
    p.add_argument("--folds", type=int, default=5, help="outer folds of --protocol (5)")
    p.add_argument("--outer-seed", type=int, default=0,
                   help="seed of the --protocol outer folds (0); other seeds show the spread")
    p.add_argument("--prcbht-profiles", nargs="*", default=None,
                   help="pRCBHT profiles measured beside the verifier in --protocol (default: "
                   "rcbht-2016 shipped-2012 cv; none to skip)")
    p.add_argument("--variants", nargs="+", default=None,
                   help="--protocol variants: full no_state_features mating_cut equal_length "
                   "(default: these) and prcbht_features (slow)")
    p.add_argument("--calibration", default="platt", choices=("platt", "isotonic", "auto"),
                   help="--protocol: the SnapVerifier's probability calibration (default platt)")
    p.add_argument("--exclude", action="append", default=[], metavar="TRIAL_ID",
                   help="--protocol: leave this shared trial out (repeatable; e.g. a label "
                   "the data README calls doubtful)")
    p.add_argument("--floor", type=float, nargs=2, action="append", default=[],
                   metavar=("SPLIT_INDEX", "MIN_BACC"),
                   help="exit 1 if the verifier's balanced accuracy (no_state_features "
                   "variant) of split number SPLIT_INDEX is below MIN_BACC (CI floor)")


def cmd_evaluate_protocol(args: argparse.Namespace) -> int:
    from rcbht.protocol import (
        OPTIONAL_VARIANTS,
        SPLITS,
        VARIANTS,
        ProtocolConfig,
        ProtocolInputError,
        attach_labels,
        report_markdown,
        run_protocol,
        shared_data_root,
        write_json,
        write_plots,
    )

    root = shared_data_root(args.shared)
    splits = tuple(args.splits or SPLITS)
    for s in splits:
        if not (root / s / "manifest.csv").is_file():
            raise CommandError(
                f"{root / s / 'manifest.csv'}: no such manifest (--shared / --splits)")
    variants = tuple(args.variants or VARIANTS)
    bad = [v for v in variants if v not in VARIANTS + OPTIONAL_VARIANTS]
    if bad:
        raise CommandError(f"--variants: unknown {bad[0]!r}; choose from "
                            f"{', '.join(VARIANTS + OPTIONAL_VARIANTS)}")
    if args.folds < 2:
        raise CommandError(f"--folds: at least 2 outer folds, got {args.folds}")
    if not 0 <= args.outer_seed < 2**32:
        raise CommandError(f"--outer-seed: a seed within [0, 2**32), got {args.outer_seed}")
    params = {} if args.calibration == "platt" else {"calibration": args.calibration}
    cfg = ProtocolConfig(outer_folds=args.folds, seed=args.outer_seed, source=args.matrices,
                         variants=variants, progress=sys.stderr.isatty(), verifier_params=params,
                         exclude=tuple(args.exclude))
    if args.prcbht_profiles is not None:
        cfg.prcbht_profiles = tuple(args.prcbht_profiles)
        cfg.with_prcbht = bool(args.prcbht_profiles)
    try:
        report = run_protocol(root, cfg, splits, [Path(s) for s in args.sweep])
    except ProtocolInputError as exc:
        raise CommandError(str(exc)) from None
    attach_labels(report, root)
    md = report_markdown(report)
    print(md)
    if args.out:
        out = Path(args.out)
        write_json(report, out / "protocol.json")
        tmp = out / ".protocol.md.tmp"
        tmp.write_text(md)
        tmp.replace(out / "protocol.md")
        plots = write_plots(report, out)
        print("written: " + ", ".join(str(p) for p in [out / "protocol.md",
                                                       out / "protocol.json", *plots]))
    status = 0
    for index, floor in args.floor:
        split = splits[int(index)]
        variant = "no_state_features" if "no_state_features" in variants else variants[0]
        got = report["splits"][split]["variants"][variant]["methods"]["SnapVerifier"][
            "balanced_accuracy"]
        ok = got >= floor
        print(f"floor {split} [{variant}]: balanced accuracy {got:.3f} "
              f"{'>=' if ok else '<'} {floor:.3f}")
        status = status or (0 if ok else 1)
    return status
