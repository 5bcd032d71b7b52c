"""Regenerate the bundled pRCBHT model from our own simulated trials (issue 12, Deliver 5).

One command rebuilds ``rcbht/models/prcbht_default.json``::

    python -m pivot.bundled_model --out rcbht/models/prcbht_default.json

It runs ``--n-success`` nominal trials (no deviation; seeds ``--seed`` .. ``--seed + N - 1``)
and ``--n-failures`` deviation trials (:data:`TRAINING_FAILURES`, seed ``--seed + 100``) with
:func:`pivot.trial.run_trial`, checks each against the simulator's ground truth, fits
:class:`rcbht.prcbht.PRCBHT` on them and writes the model atomically. Tables and thresholds come
from the successes only (the paper trained on seven); the failures serve only the ``cv``
profile's cross-validated choice of its setting (the default: the paper's thresholds, the
averaged training belief, sit at the saturated belief of our near-identical nominal runs, so
the fixed profiles reject about half of held-out nominal runs by 1e-5; see
``docs/accuracy.md``). The same seeds give the same bytes: the trial folders get
seed-derived names and the model records no time stamp or temporary path.

This lives in ``pivot`` because ``rcbht`` must not import the simulator; ``pivot`` may use
``rcbht``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from pivot.trial import TrialConfig, run_trial
from rcbht.prcbht import PRCBHT

DEFAULT_N_SUCCESS = 7
DEFAULT_PRCBHT_PROFILE = "cv"
"""Profile of the bundled model: see the pRCBHT section of ``docs/accuracy.md``."""
DEFAULT_PIVOT_PROFILE = "paper"
EXIT_OK, EXIT_ERROR, EXIT_USAGE = 0, 1, 2
FAILURE_SEED_OFFSET = 100
TRAINING_FAILURES: tuple[tuple[float, float, float], ...] = (
    (0.006, 0.0, 0.0), (0.0, -0.006, 0.0), (0.0, 0.0, -0.2))
"""(dx m, dy m, dyaw rad) of the training failures: single-component deviations that fail in
our physics, other values than the deviation runs the docs report verdicts on."""


class BundledModelError(RuntimeError):
    """A training trial the simulator did not call a success, or a bad parameter."""


def trial_name(seed: int, deviation: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> str:
    """Folder name of a training trial (also its name in the model)."""
    if not any(deviation):
        return f"snapsense-nominal-seed{seed:03d}"
    dev = "".join(f"{n}{v:+g}" for n, v in zip(("dx", "dy", "dyaw"), deviation, strict=True)
                  if v)
    return f"snapsense-{dev}-seed{seed:03d}"


def simulate_successes(folder: Path, n_success: int, first_seed: int = 0,
                       pivot_profile: str = DEFAULT_PIVOT_PROFILE,
                       progress: bool | None = None) -> list[Path]:
    """Run ``n_success`` nominal trials into ``folder``; raise if any of them fails.

    Returns the trial folders in seed order.
    """
    if n_success < 1:
        raise BundledModelError(f"--n-success {n_success}: must be >= 1")
    if first_seed < 0:
        raise BundledModelError(f"--seed {first_seed}: must be >= 0")
    from tqdm import tqdm

    seeds = range(first_seed, first_seed + n_success)
    folders = []
    for seed in tqdm(seeds, desc="nominal trials", unit="trial", file=sys.stderr,
                     disable=not sys.stderr.isatty() if progress is None else not progress):
        out = folder / trial_name(seed)
        result = run_trial(TrialConfig(out_dir=out, seed=seed, profile=pivot_profile))
        if not result.success:
            raise BundledModelError(
                f"nominal trial seed {seed} ({out}) failed in the simulator "
                f"({result.end_reason}); the bundled model trains on successes only")
        folders.append(out)
    return folders


def simulate_failures(folder: Path, n_failures: int, seed: int,
                      pivot_profile: str = DEFAULT_PIVOT_PROFILE) -> list[Path]:
    """Run the first ``n_failures`` of :data:`TRAINING_FAILURES`; raise if one succeeds."""
    if not 0 <= n_failures <= len(TRAINING_FAILURES):
        raise BundledModelError(f"--n-failures {n_failures}: must be in "
                                f"0..{len(TRAINING_FAILURES)}")
    folders = []
    for dx, dy, dyaw in TRAINING_FAILURES[:n_failures]:
        out = folder / trial_name(seed, (dx, dy, dyaw))
        result = run_trial(TrialConfig(out_dir=out, seed=seed, dx=dx, dy=dy, dyaw=dyaw,
                                       profile=pivot_profile))
        if result.success:
            raise BundledModelError(f"deviation trial {out.name} succeeded in the simulator; "
                                    "it cannot serve as a training failure")
        folders.append(out)
    return folders


def train_bundled(successes: Sequence[Path], failures: Sequence[Path], seed: int,
                  prcbht_profile: str = DEFAULT_PRCBHT_PROFILE,
                  pivot_profile: str = DEFAULT_PIVOT_PROFILE) -> PRCBHT:
    """Fit the pRCBHT on the trial folders and record where they came from."""
    labels = ["success"] * len(successes) + ["failure"] * len(failures)
    model = PRCBHT(profile=prcbht_profile).fit([*successes, *failures], labels)
    model.training_["source"] = (
        "snapsense simulated trials (pivot.trial.run_trial, pivot profile "
        f"{pivot_profile}): {len(successes)} nominal successes, seeds {seed}.."
        f"{seed + len(successes) - 1}; {len(failures)} deviation failures, seed "
        f"{seed + FAILURE_SEED_OFFSET} (labels = simulator ground truth)")
    model.training_["command"] = regeneration_command(len(successes), len(failures), seed,
                                                      prcbht_profile)
    return model


def regeneration_command(n_success: int, n_failures: int, seed: int,
                         prcbht_profile: str) -> str:
    cmd = "python -m pivot.bundled_model --out rcbht/models/prcbht_default.json"
    if n_success != DEFAULT_N_SUCCESS:
        cmd += f" --n-success {n_success}"
    if n_failures != len(TRAINING_FAILURES):
        cmd += f" --n-failures {n_failures}"
    if seed != 0:
        cmd += f" --seed {seed}"
    if prcbht_profile != DEFAULT_PRCBHT_PROFILE:
        cmd += f" --profile {prcbht_profile}"
    return cmd


def regenerate(out: Path, n_success: int = DEFAULT_N_SUCCESS,
               n_failures: int = len(TRAINING_FAILURES), seed: int = 0,
               prcbht_profile: str = DEFAULT_PRCBHT_PROFILE,
               pivot_profile: str = DEFAULT_PIVOT_PROFILE, keep_trials: Path | None = None,
               progress: bool | None = None) -> PRCBHT:
    """Simulate, fit and save the model to ``out`` (atomically); return the model.

    ``keep_trials``: write the trial folders there (must not exist) instead of a temporary
    folder that is removed afterwards.
    """
    PRCBHT(profile=prcbht_profile)  # a bad profile fails before minutes of simulation
    if keep_trials is not None and keep_trials.exists():
        raise BundledModelError(f"--keep-trials {keep_trials}: exists already")
    with tempfile.TemporaryDirectory(prefix="snapsense-bundled-") as tmp:
        folder = keep_trials if keep_trials is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        successes = simulate_successes(folder, n_success, seed, pivot_profile, progress)
        failures = simulate_failures(folder, n_failures, seed + FAILURE_SEED_OFFSET,
                                     pivot_profile)
        model = train_bundled(successes, failures, seed, prcbht_profile, pivot_profile)
    model.save(out)
    return model


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m pivot.bundled_model",
        description="Regenerate the bundled pRCBHT model from nominal simulated trials.")
    p.add_argument("--out", type=Path, required=True, help="model JSON to write")
    p.add_argument("--n-success", type=int, default=DEFAULT_N_SUCCESS,
                   help="number of nominal training trials (default 7, as the paper)")
    p.add_argument("--n-failures", type=int, default=len(TRAINING_FAILURES),
                   help="number of deviation failures (for the cv choice; default all "
                   f"{len(TRAINING_FAILURES)})")
    p.add_argument("--seed", type=int, default=0, help="first seed (seeds seed..seed+N-1)")
    p.add_argument("--profile", default=DEFAULT_PRCBHT_PROFILE,
                   help=f"pRCBHT profile (default {DEFAULT_PRCBHT_PROFILE})")
    p.add_argument("--keep-trials", type=Path, default=None,
                   help="keep the simulated trial folders in this new folder")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        model = regenerate(args.out, args.n_success, args.n_failures, args.seed, args.profile,
                           keep_trials=args.keep_trials)
    except (BundledModelError, ValueError) as exc:
        print(f"pivot.bundled_model: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    theta = " / ".join(f"{s} {v:.3f}" for s, v in model.thresholds_.items())
    chosen = (model.cv_results_ or {}).get("chosen")
    print(f"wrote {args.out}: profile {args.profile}"
          + (f" (chose {chosen})" if chosen else "")
          + f"; {model.training_['source']}; thresholds {theta}")
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
