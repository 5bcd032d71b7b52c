"""Read the Octave oracle's final taxonomy matrices (`<trial>/rcbht_octave/full_precision/`).

Formats: `shared/data/rcbht_octave.md`. The final stages are `segments: clean`,
`composites: pass4` and `llbs: pass5` (the matrices the original passes on to the next layer).
Used to develop and cross-check the verifier's features independently of our own taxonomy.
"""

from __future__ import annotations

import csv
import gzip
from pathlib import Path

import numpy as np

from rcbht.features import AXES, TaxonomyMatrices

FINAL_STAGES = {"segments": ("clean", 7), "composites": ("pass4", 11), "llbs": ("pass5", 17)}


class OracleMissingError(FileNotFoundError):
    """The trial has no (complete) oracle dump."""


def _read_stage(path: Path, stage: str, n_cols: int) -> dict[str, np.ndarray]:
    rows: dict[str, list[list[float]]] = {axis: [] for axis in AXES}
    with gzip.open(path, "rt", newline="") as handle:
        reader = csv.reader(handle)
        next(reader)
        for rec in reader:
            if rec[1] == stage:
                rows[rec[0]].append([float(v) for v in rec[3 : 3 + n_cols]])
    return {a: np.asarray(r, dtype=float).reshape(-1, n_cols) for a, r in rows.items()}


def load_oracle_matrices(trial_dir: str | Path, t_end_s: float | None = None) -> TaxonomyMatrices:
    """The oracle's final matrices and state times of one trial folder.

    `t_end_s` (last wrench sample) defaults to the largest time in the matrices.
    """
    fp = Path(trial_dir) / "rcbht_octave" / "full_precision"
    if not (fp / "llbs.csv.gz").is_file():
        raise OracleMissingError(f"{fp}: no oracle dump (llbs.csv.gz missing)")
    mats = {
        key: _read_stage(fp / f"{key}.csv.gz", stage, n)
        for key, (stage, n) in FINAL_STAGES.items()
    }
    # The trial's own state file (the oracle's state.csv is SD, with the data end appended).
    from rcbht.trial import STATE_FILES, read_state_times

    times: list[float] = []
    for name in STATE_FILES["R"]:
        if (Path(trial_dir) / name).is_file():
            times = list(read_state_times(Path(trial_dir) / name)[0])
            break
    if t_end_s is None:
        t_end_s = max(float(m[:, 4].max()) for m in mats["segments"].values() if m.size)
    return TaxonomyMatrices(
        primitives=mats["segments"],
        compositions=mats["composites"],
        llbs=mats["llbs"],
        state_times_s=np.asarray(times, dtype=float),
        t_end_s=float(t_end_s),
        name=Path(trial_dir).name,
    )
