"""``rcbht diagnose-train`` and ``rcbht diagnose`` (issue 11; thin over rcbht.diagnosis).

Labels of a training trial, first found wins: ``--labels`` manifest (columns trial_id, dx, dy,
dyaw), the trial's ``trial.json`` (snapsense runs), the offsets in the folder name (the
authors' SIM error set). Trials without a deviation (success runs, the ``XX`` folder) are
skipped; ``--exclude`` drops names (the untrustworthy ones of the data README: see
``UNTRUSTED_HIRO_SIM``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rcbht.cli import CommandError, find_trial_dirs

UNTRUSTED_HIRO_SIM: tuple[str, ...] = (
    "FC003b+x0.0085-y0.005",  # the -0.005 was a z offset before the Dec-2016 renaming
    "XX+x0.0075-y0.005",  # its ReadMe names another run (FC002b ... -z0.531)
    "FC001-x0.01",  # negative x, although x deviations are positive only
    "XX+x0.0085+r0.1745", "XX+r0.1745",  # one run under two names
    "XX-y0.0094+r0.1901", "XX+y0.0094+r0.1901",  # one run under two names
)
"""Folder-name fragments of ``../shared/data/hiro_sim/README.md`` Quirk 16 and Size (1)."""




def _prepare(d: Path, prcbht, taxonomy: bool):
    from .diagnosis import prepare_input
    from .taxonomy import AnalysisError
    from .trial import TrialFormatError

    try:
        return prepare_input(d, prcbht, taxonomy=taxonomy)
    except (TrialFormatError, FileNotFoundError, AnalysisError) as exc:
        raise CommandError(str(exc)) from None


def _collect(dirs: list[Path], table: dict, excluded: tuple[str, ...], model, prcbht,
             desc: str) -> tuple[list, list, list[str], list[tuple[str, str]]]:
    """Feature rows, labels, names and skipped (name, why) of labelled trial folders."""
    from tqdm import tqdm

    from .diagnosis import DiagnosisError, label_from_trial_json, parse_deviation_name

    X, labels, names, skipped = [], [], [], []
    for d in tqdm(dirs, desc=desc, unit="trial", disable=not sys.stderr.isatty()):
        name = d.resolve().name
        if any(frag in name for frag in excluded):
            skipped.append((name, "excluded"))
            continue
        try:
            label = table.get(name) or label_from_trial_json(d) or parse_deviation_name(name)
            if label is None or label.is_zero:
                skipped.append((name, "no deviation"))
                continue
            X.append(model.features(_prepare(d, prcbht, model.needs_taxonomy)))
        except DiagnosisError as exc:
            raise CommandError(str(exc)) from None
        labels.append(label)
        names.append(f"{d.resolve().parent.name}/{name}")  # sweeps repeat trial_NNNNN
    return X, labels, names, skipped


def _cmd_diagnose_train(args: argparse.Namespace) -> int:
    import numpy as np

    from .diagnosis import (
        DeviationDiagnoser,
        DiagnosisError,
        cross_validate,
        evaluate,
        read_labels_csv,
    )

    if args.alpha is not None and not (args.alpha > 0):
        raise CommandError(f"--alpha must be positive, got {args.alpha}")
    if args.cv < 0 or args.cv == 1:
        raise CommandError(f"--cv must be 0 (none) or at least 2, got {args.cv}")
    if args.plot and not (args.cv or args.test):
        raise CommandError("--plot needs --cv K (K >= 2) or --test")
    try:
        table = read_labels_csv(args.labels) if args.labels else {}
    except DiagnosisError as exc:
        raise CommandError(str(exc)) from None
    excluded = tuple(args.exclude or ()) + (UNTRUSTED_HIRO_SIM if args.exclude_untrusted
                                            else ())
    dirs = find_trial_dirs(args.trial_dirs)
    test_dirs = find_trial_dirs([p for group in args.test for p in group]) if args.test else []
    params = {"alpha": args.alpha, "taxonomy": args.taxonomy, "use_beliefs": args.beliefs}
    model = DeviationDiagnoser(seed=args.seed, **params)
    prcbht = None
    if args.beliefs:
        from .prcbht import load_bundled

        prcbht = load_bundled()
    X, labels, names, skipped = _collect(dirs, table, excluded, model, prcbht,
                                         "diagnose-train")
    if len(labels) < 4:
        raise CommandError(f"{len(labels)} labelled trials with a deviation; at least 4 needed")
    test = None
    if test_dirs:
        Xt, labels_t, names_t, _ = _collect(test_dirs, table, excluded, model, prcbht, "test")
        if not labels_t:
            raise CommandError("--test: no labelled trial with a deviation")
        overlap = sorted({d.resolve() for d in dirs} & {d.resolve() for d in test_dirs})
        if overlap:
            raise CommandError(f"--test: {overlap[0]} is also a training trial")
    X = np.asarray(X)
    groups = [lb.group_key() for lb in labels]
    try:
        model.fit(X, labels, groups)
        cv = (cross_validate(X, labels, groups, args.cv, args.seed, **params)
              if args.cv else None)
        if test_dirs:
            test = evaluate(model, np.asarray(Xt), labels_t)
    except DiagnosisError as exc:
        raise CommandError(str(exc)) from None
    if cv is not None:
        model.training_["cross_validation"] = {k: cv[k] for k in ("folds", "all", "single",
                                                                  "multi")}
    if test is not None:
        model.training_["test"] = {"n_trials": len(labels_t),
                                   **{k: test[k] for k in ("all", "single", "multi")}}
    if args.plot:
        from .diagnosis_plot import plot_cross_validation

        plot_cross_validation((cv or test)["rows"], args.plot,
                              "grouped cross-validation" if cv is not None else "test trials")
    model.training_["trials"] = names
    model.training_["excluded"] = [n for n, why in skipped if why == "excluded"]
    model.save(args.out)
    summary = {"out": str(args.out), "n_trials": len(labels), "skipped": len(skipped),
               "excluded": model.training_["excluded"], "types": model.training_["types"],
               "alpha": model.model_["alpha"]}
    if cv is not None:
        summary["cross_validation"] = model.training_["cross_validation"]
    if test is not None:
        summary["test"] = model.training_["test"]
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    print(f"diagnoser: {len(labels)} trials ({summary['types']}), {len(skipped)} skipped, "
          f"alpha {model.model_['alpha']:g}, written {args.out}")
    for title, res in ((f"grouped {cv['folds']}-fold CV" if cv else "", cv),
                       (f"test ({len(test_dirs)} folders)", test)):
        if res is None:
            continue
        for part in ("all", "single", "multi"):
            f = res[part]
            if not f["n"]:
                continue
            mae = f["median_abs_error"]
            cs = f["component_sign_accuracy"]
            print(f"  {title}, {part} ({f['n']} trials): type {f['type_accuracy']:.3f}, sign "
                  f"{f['sign_accuracy'] or 0:.3f}, median |error| x {_mm(mae['x'])} mm, y "
                  f"{_mm(mae['y'])} mm, yaw {_mm(mae['yaw'])} mrad; sign per component x "
                  f"{_share(cs['x'])}, y {_share(cs['y'])}, yaw {_share(cs['yaw'])}")
    return 0


def _share(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{1000 * v:.2f}"


def _add_diagnose_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "diagnose-train", help="fit the deviation diagnoser on labelled failure trials",
        description="Fit the deviation diagnoser (type x/y/yaw, sign, magnitude) on trial "
        "folders whose deviation is known (--labels manifest, trial.json or the folder name) "
        "and write it as JSON.")
    p.add_argument("trial_dirs", nargs="+", metavar="TRIAL_DIR")
    p.add_argument("--labels", metavar="CSV", help="manifest with trial_id, dx, dy, dyaw "
                   "(m, m, rad)")
    p.add_argument("--out", required=True, metavar="MODEL.json")
    p.add_argument("--exclude", action="append", metavar="NAME",
                   help="skip trials whose folder name contains NAME (repeatable)")
    p.add_argument("--exclude-untrusted", action="store_true",
                   help="skip the untrustworthy names of the hiro_sim README (Quirk 16)")
    p.add_argument("--cv", type=int, default=5, metavar="K",
                   help="grouped K-fold cross-validation figures (0: none; default 5)")
    p.add_argument("--alpha", type=float, default=None,
                   help="ridge strength (default: chosen by grouped CV in the training set)")
    p.add_argument("--taxonomy", action="store_true",
                   help="also the taxonomy features of Approach, Rotation, Snap (off: they "
                   "lower the accuracy, docs/accuracy.md)")
    p.add_argument("--beliefs", action="store_true", help="also the bundled pRCBHT beliefs")
    p.add_argument("--test", action="append", nargs="+", metavar="TRIAL_DIR",
                   help="held-out trial folders: the fitted model's figures on them")
    p.add_argument("--plot", metavar="PNG",
                   help="estimated vs true offsets of the CV (or, with --cv 0, of --test)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_cmd_diagnose_train)


def _cmd_diagnose(args: argparse.Namespace) -> int:
    from .diagnosis import DeviationDiagnoser, DiagnosisError

    if not args.model:
        raise CommandError("--model: no diagnoser given (fit one with rcbht diagnose-train)")
    try:
        model = DeviationDiagnoser.load(args.model)
    except DiagnosisError as exc:
        raise CommandError(str(exc)) from None
    prcbht = None
    if model.use_beliefs:
        from .prcbht import load_bundled

        prcbht = load_bundled()
    dirs = find_trial_dirs(args.trials)
    out = []
    for d in dirs:
        try:
            out.append(model.diagnose(_prepare(d, prcbht, model.needs_taxonomy)))
        except DiagnosisError as exc:
            raise CommandError(str(exc)) from None
    if args.json:
        payload = [d.to_json() for d in out]
        print(json.dumps(payload if len(payload) > 1 else payload[0], indent=1))
    else:
        for d in out:
            p = " ".join(f"{k} {v:.2f}" for k, v in d.probabilities.items())
            scale = 1000.0
            unit = "mm" if d.unit == "m" else "mrad"
            print(f"{d.trial}: {'+' if d.sign > 0 else '-'}{d.type} "
                  f"{scale * d.magnitude:.1f} ± {scale * d.magnitude_sigma:.1f} {unit} "
                  f"(p type: {p}; p sign {d.sign_probability:.2f})")
            est = d.estimate
            print(f"  estimate dx {1000 * est[0]:+.1f} mm, dy {1000 * est[1]:+.1f} mm, dyaw "
                  f"{1000 * est[2]:+.0f} mrad")
            if d.note:
                print(f"  note: {d.note}")
            else:
                print("  because: " + ", ".join(f"{n} {c:+.2f}" for n, c in d.contributions))
    return 0


def _add_diagnose(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "diagnose", help="diagnose which approach deviation made trials fail",
        description="Estimate the deviation (type x/y/yaw, sign, magnitude ± sigma, "
        "probability per type) of each trial folder with a diagnoser from diagnose-train.")
    p.add_argument("trials", nargs="+", metavar="TRIAL")
    p.add_argument("--model", metavar="M", help="diagnoser JSON (from rcbht diagnose-train)")
    p.add_argument("--json", action="store_true", help="print JSON (one object per trial)")
    p.set_defaults(func=_cmd_diagnose)


add_diagnose_train = _add_diagnose_train
add_diagnose = _add_diagnose
