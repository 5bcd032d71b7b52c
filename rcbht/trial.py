"""Reader for the lab's trial folders (spec §2): wrench log, state file, the state vector SD.

A trial folder holds a wrench file (``R_Torques.dat``, or ``Torques.dat`` in old right-arm
logs, ``L_Torques.dat`` for the left arm) with one sample per line, ``t Fx Fy Fz Mx My Mz``
(s, N, Nm, in the file's frame: the end-effector/tool frame for the HIRO logs), whitespace
separated (trailing tabs are fine), and a state file (``R_State.dat`` / ``State.dat`` /
``L_State.dat``) with the automaton transition times, one per line.

State times, as the original (spec §2.2, E-49; ``../shared/data/hiro_sim/README.md`` Quirks):

* the state file is context, not truth: it may list fewer than four times (failed runs);
* state times **beyond the end of the data** are kept as they are (no sorting, clipping or
  warning); :func:`state_vector` then appends the data end time, so SD becomes non-monotonic
  (e.g. ``[0, 32.99, 3.415]``) and the states past the data end simply hold nothing. Pass
  ``strict_states=True`` to reject such files instead;
* a line holding several numbers contributes its first number only (the original reads
  column 1 of the loaded matrix);
* state times **before the first sample** are an error (no consumer can place them);
* an empty state file is an error (the original crashes on it).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rcbht.profiles import DEFAULT_PROFILE, get_profile

WRENCH_FILES = {"R": ("R_Torques.dat", "Torques.dat"), "L": ("L_Torques.dat",)}
STATE_FILES = {"R": ("R_State.dat", "State.dat"), "L": ("L_State.dat",)}
N_WRENCH_COLUMNS = 7


class TrialFormatError(ValueError):
    """A defect in a trial's files; the message is one line naming the file (and line)."""


@dataclass(frozen=True)
class Trial:
    """One arm of one logged trial.

    ``time_s`` (n,) sample times in s as written in the file (strictly increasing);
    ``wrench`` (n, 6) columns Fx Fy Fz [N], Mx My Mz [Nm] in the file's (sensor/tool) frame;
    ``state_times_s`` the first number of each line of the state file, as written;
    ``period_s`` the median sampling period; ``arm`` "R" or "L".
    """

    name: str
    path: Path
    time_s: np.ndarray
    wrench: np.ndarray
    state_times_s: tuple[float, ...]
    period_s: float
    arm: str

    @property
    def n_samples(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def t_end_s(self) -> float:
        return float(self.time_s[-1])


def state_vector(state_times_s: Iterable[float], t_end_s: float) -> np.ndarray:
    """The original's SD (spec §2.2): state start times plus the end of the task.

    With five entries the fifth is replaced by ``t_end_s``; otherwise ``t_end_s`` is appended
    unless the last entry already equals it. No other check: times beyond the data end stay,
    and SD is then non-monotonic.
    """
    sd = [float(v) for v in state_times_s]
    if not sd:
        raise ValueError("state vector needs at least one state time")
    if len(sd) == 5:
        sd[4] = float(t_end_s)
    elif sd[-1] != t_end_s:
        sd.append(float(t_end_s))
    return np.asarray(sd, dtype=np.float64)


def trial_state_vector(trial: Trial) -> np.ndarray:
    """:func:`state_vector` of a trial's state times and its last sample time."""
    return state_vector(trial.state_times_s, trial.t_end_s)


def _pick(folder: Path, names: tuple[str, ...]) -> Path | None:
    for name in names:
        if (folder / name).is_file():
            return folder / name
    return None


def is_trial_dir(path: Path | str) -> bool:
    """True if ``path`` is a folder holding ``R_Torques.dat`` or ``Torques.dat``."""
    path = Path(path)
    return path.is_dir() and _pick(path, WRENCH_FILES["R"]) is not None


def find_trials(paths: Iterable[Path | str]) -> list[Path]:
    """Trial folders under ``paths``, sorted, without duplicates.

    A path that holds ``R_Torques.dat`` or ``Torques.dat`` is a trial; otherwise every
    sub-folder (recursively) that does is one. Other files and folders are ignored; a trial's
    own sub-folders are not searched. A path that does not exist raises ``FileNotFoundError``.
    """
    found: set[Path] = set()
    seen: set[Path] = set()  # resolved folders already searched (symbolic-link cycles)
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such file or folder")
        if not p.is_dir():
            continue
        stack = [p]
        while stack:
            d = stack.pop()
            real = d.resolve()
            if real in seen:
                continue
            seen.add(real)
            if is_trial_dir(d):
                found.add(d)
                continue
            try:
                children = [c for c in d.iterdir() if c.is_dir()]
            except PermissionError:
                continue
            stack.extend(children)
    return sorted(found)


def _read_lines(path: Path) -> list[tuple[int, list[str]]]:
    """Non-blank lines of ``path`` as (1-based line number, whitespace tokens)."""
    try:
        text = path.read_text(encoding="ascii", errors="strict")
    except UnicodeDecodeError as exc:
        raise TrialFormatError(f"{path}: not an ASCII text file ({exc.reason})") from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        tokens = line.split()
        if tokens:
            rows.append((lineno, tokens))
    if not rows:
        raise TrialFormatError(f"{path}: empty file")
    return rows


def _to_float(path: Path, lineno: int, token: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise TrialFormatError(f"{path}:{lineno}: not a number: {token!r}") from None
    if not math.isfinite(value):
        raise TrialFormatError(f"{path}:{lineno}: non-finite value {token!r}")
    return value


def _load_clean(path: Path, min_samples: int) -> np.ndarray | None:
    """NumPy's C parser for a well-formed file; None when anything needs a closer look."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            data = np.loadtxt(path, dtype=np.float64, comments=None, ndmin=2)
    except (ValueError, UserWarning, UnicodeDecodeError):
        return None
    if (data.shape[0] < max(min_samples, 1) or data.shape[1] < N_WRENCH_COLUMNS
            or not np.isfinite(data[:, :N_WRENCH_COLUMNS]).all()
            or not (np.diff(data[:, 0]) > 0.0).all()):
        return None
    return data


def read_wrench(path: Path | str, min_samples: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Parse a wrench file: (time_s (n,), wrench (n, 6)). Columns past the 7th are ignored
    (as the original), but every line must have the same number of columns (>= 7)."""
    path = Path(path)
    data = _load_clean(path, min_samples)
    if data is not None:
        return (np.ascontiguousarray(data[:, 0]),
                np.ascontiguousarray(data[:, 1:N_WRENCH_COLUMNS]))
    # Line by line, to name the defect and its line.
    rows = _read_lines(path)
    n_cols = len(rows[0][1])
    if n_cols < N_WRENCH_COLUMNS:
        raise TrialFormatError(
            f"{path}:{rows[0][0]}: {n_cols} columns, expected {N_WRENCH_COLUMNS} "
            "(t Fx Fy Fz Mx My Mz)")
    for lineno, tokens in rows:
        if len(tokens) != n_cols:
            raise TrialFormatError(
                f"{path}:{lineno}: {len(tokens)} columns, expected {n_cols} as on line "
                f"{rows[0][0]}")
    flat = [tok for _, tokens in rows for tok in tokens[:N_WRENCH_COLUMNS]]
    try:
        data = np.array(flat, dtype=np.float64).reshape(len(rows), N_WRENCH_COLUMNS)
    except ValueError:
        data = None
    if data is None or not np.isfinite(data).all():
        # Slow path only to name the offending line.
        for lineno, tokens in rows:
            for tok in tokens[:N_WRENCH_COLUMNS]:
                _to_float(path, lineno, tok)
        raise TrialFormatError(f"{path}: unreadable numbers")  # pragma: no cover
    if len(rows) < min_samples:
        raise TrialFormatError(
            f"{path}: {len(rows)} samples, at least {min_samples} needed for one "
            "regression window")
    time_s = data[:, 0].copy()
    dt = np.diff(time_s)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        kind = "duplicate" if dt[bad[0]] == 0.0 else "non-monotonic"
        raise TrialFormatError(
            f"{path}:{rows[k][0]}: {kind} time {time_s[k]!r} after {time_s[k - 1]!r}")
    return time_s, np.ascontiguousarray(data[:, 1:N_WRENCH_COLUMNS])


def read_state_times(path: Path | str) -> tuple[tuple[float, ...], list[int]]:
    """Parse a state file: (first number of each non-blank line, their line numbers)."""
    path = Path(path)
    rows = _read_lines(path)
    values = []
    for lineno, tokens in rows:
        for tok in tokens[1:]:
            _to_float(path, lineno, tok)  # reject text anywhere on the line
        values.append(_to_float(path, lineno, tokens[0]))
    return tuple(values), [lineno for lineno, _ in rows]


def read_trial(
    path: Path | str,
    arm: str = "R",
    *,
    strict_states: bool = False,
    state_arm: str | None = None,
    min_samples: int | None = None,
) -> Trial:
    """Read one arm of a trial folder.

    ``arm`` "R" reads ``R_Torques.dat`` (else ``Torques.dat``), "L" reads ``L_Torques.dat``.
    The state file is that of ``state_arm``; by default the right arm's for both arms, as
    the original (E-34: the left arm uses the right arm's state vector), falling back to the
    arm's own file. ``strict_states`` also rejects state times beyond the data end (see the
    module docstring for the default). ``min_samples`` defaults to one regression window of
    the default profile (W + 1 samples). Raises :class:`TrialFormatError` on any defect,
    ``FileNotFoundError`` when a file is missing.
    """
    folder = Path(path)
    if arm not in WRENCH_FILES:
        raise ValueError(f"arm must be 'R' or 'L', not {arm!r}")
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a trial folder")
    wrench_path = _pick(folder, WRENCH_FILES[arm])
    if wrench_path is None:
        raise FileNotFoundError(f"{folder}: no {' or '.join(WRENCH_FILES[arm])}")
    candidates = STATE_FILES[state_arm or "R"] + (STATE_FILES[arm] if state_arm is None else ())
    state_path = _pick(folder, candidates)
    if state_path is None:
        raise FileNotFoundError(f"{folder}: no {' or '.join(candidates)}")
    if min_samples is None:
        min_samples = get_profile(DEFAULT_PROFILE).primitives.window_length + 1
    time_s, wrench = read_wrench(wrench_path, min_samples=min_samples)
    states, state_lines = read_state_times(state_path)
    t0, t1 = float(time_s[0]), float(time_s[-1])
    for value, lineno in zip(states, state_lines, strict=True):
        if value < t0:
            raise TrialFormatError(
                f"{state_path}:{lineno}: state time {value!r} before the first sample "
                f"({t0!r} s in {wrench_path.name})")
        if strict_states and value > t1:
            raise TrialFormatError(
                f"{state_path}:{lineno}: state time {value!r} beyond the last sample "
                f"({t1!r} s in {wrench_path.name})")
    period = float(np.median(np.diff(time_s)))
    time_s.setflags(write=False)
    wrench.setflags(write=False)
    return Trial(
        name=folder.resolve().name,
        path=folder,
        time_s=time_s,
        wrench=wrench,
        state_times_s=states,
        period_s=period,
        arm=arm,
    )
