"""Trial folders in the lab's log format (pivot.md §9), written atomically.

Files, all tab-separated, one row per 5 ms control cycle, time in column 1 (s from 0):

* ``R_Torques.dat`` (t Fx Fy Fz Mx My Mz): the filtered wrench rotated into the **world
  frame W** (R_WS·w_S), moments about the wrist-roll (RARM_JOINT5) origin; the environment's
  wrench on the robot (pressing down reads +Fz). This is the frame and sign of the authors'
  one-arm SideApproach logs (pivot.md §4.3, §9), so their tools and ours read either.
* ``R_localTorques.dat`` (t Fx Fy Fz Mx My Mz): the same wrench in the **sensor frame S**
  (RARM_JOINT5 link axes).
* ``R_CartPos.dat`` (t x y z roll pitch yaw): TCP pose in W from FK of the commanded angles
  (m, OpenHRP rpy in rad).
* ``R_Angles.dat`` (t q0 … q5): commanded right-arm joint angles (rad).
* ``R_State.dat``: start times of Approach, Rotation, Snap, Mating as reached, one per line.
* ``trial.json``: seed, deviations, profile, version, ground truth, frame of every file.

Data rows follow the original writer: ``t\\t`` then every value followed by ``" \\t"``, 6
significant digits (C++ ``ostream`` default). The folder is first written under a temporary
name beside the target and then renamed, so an interrupted run leaves no half trial.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

WRENCH_FILE = "R_Torques.dat"
LOCAL_WRENCH_FILE = "R_localTorques.dat"
CARTPOS_FILE = "R_CartPos.dat"
ANGLES_FILE = "R_Angles.dat"
STATE_FILE = "R_State.dat"
META_FILE = "trial.json"

FILE_FRAMES: dict[str, str] = {
    WRENCH_FILE: (
        "W: world frame (WAIST; x forward, y left, z up); filtered wrench on the robot, "
        "moments about the wrist-roll (RARM_JOINT5) origin; N, N m"
    ),
    LOCAL_WRENCH_FILE: (
        "S: sensor frame = RARM_JOINT5 link axes, origin at the wrist-roll joint; filtered "
        "wrench on the robot; N, N m"
    ),
    CARTPOS_FILE: "W: TCP position (m) and OpenHRP rpy R = Rz(yaw) Ry(pitch) Rx(roll) (rad)",
    ANGLES_FILE: "joint space: commanded RARM_JOINT0..5 (rad)",
}


def format_row(t: float, values: Sequence[float]) -> str:
    """One data line as the original ``WriteFiles``: ``t\\t`` + ``v \\t`` per value + newline."""
    return f"{t:g}\t" + "".join(f"{v:g} \t" for v in values) + "\n"


def format_table(time_s: np.ndarray, rows: np.ndarray) -> str:
    rows = np.asarray(rows, float)
    if rows.ndim != 2 or rows.shape[0] != len(time_s):
        raise ValueError(f"rows: expected shape ({len(time_s)}, k), got {rows.shape}")
    return "".join(format_row(float(t), r) for t, r in zip(time_s, rows, strict=True))


def format_state_times(times_s: Sequence[float]) -> str:
    """State start times, one per line; the first (Approach) is written ``0.0`` as the original."""
    lines = []
    for i, t in enumerate(times_s):
        lines.append("0.0" if i == 0 and t == 0.0 else f"{t:g}")
    return "\n".join(lines) + "\n"


@dataclass
class TrialLog:
    """Per-cycle records of one trial, appended by the runner, written by :func:`write_trial`."""

    time_s: list[float] = field(default_factory=list)
    wrench_W: list[np.ndarray] = field(default_factory=list)
    wrench_S: list[np.ndarray] = field(default_factory=list)
    tcp_pose_W: list[np.ndarray] = field(default_factory=list)
    q_cmd: list[np.ndarray] = field(default_factory=list)
    state: list[str] = field(default_factory=list)

    def append(
        self,
        t: float,
        wrench_W: np.ndarray,
        wrench_S: np.ndarray,
        tcp_pose_W: np.ndarray,
        q_cmd: np.ndarray,
        state: str,
    ) -> None:
        self.time_s.append(float(t))
        self.wrench_W.append(np.array(wrench_W, float))
        self.wrench_S.append(np.array(wrench_S, float))
        self.tcp_pose_W.append(np.array(tcp_pose_W, float))
        self.q_cmd.append(np.array(q_cmd, float))
        self.state.append(state)

    def arrays(self) -> dict[str, np.ndarray]:
        n = len(self.time_s)

        def stack(xs: list[np.ndarray], k: int) -> np.ndarray:
            return np.vstack(xs) if xs else np.zeros((n, k))

        return {
            "time_s": np.asarray(self.time_s, float),
            "wrench_W": stack(self.wrench_W, 6),
            "wrench_S": stack(self.wrench_S, 6),
            "tcp_pose_W": stack(self.tcp_pose_W, 6),
            "q_cmd": stack(self.q_cmd, 6),
        }


def write_trial(
    folder: str | os.PathLike,
    log: TrialLog,
    state_times_s: Sequence[float],
    meta: dict,
    add_files: Callable[[Path], None] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write one trial folder atomically (temporary sibling folder, then rename).

    ``meta`` goes to ``trial.json`` (with ``files`` naming each file's frame added);
    ``add_files(tmp_folder)`` may add more files (e.g. a PNG) before the rename.
    Raises ``FileExistsError`` if the folder exists and ``overwrite`` is false.
    """
    folder = Path(folder)
    if folder.exists() and not overwrite:
        raise FileExistsError(f"{folder}: trial folder exists already")
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.tmp-", dir=folder.parent))
    try:
        a = log.arrays()
        t = a["time_s"]
        (tmp / WRENCH_FILE).write_text(format_table(t, a["wrench_W"]), encoding="ascii")
        (tmp / LOCAL_WRENCH_FILE).write_text(format_table(t, a["wrench_S"]), encoding="ascii")
        (tmp / CARTPOS_FILE).write_text(format_table(t, a["tcp_pose_W"]), encoding="ascii")
        (tmp / ANGLES_FILE).write_text(format_table(t, a["q_cmd"]), encoding="ascii")
        (tmp / STATE_FILE).write_text(format_state_times(state_times_s), encoding="ascii")
        meta = dict(meta)
        meta["files"] = dict(FILE_FRAMES) | {
            STATE_FILE: "start times (s) of Approach, Rotation, Snap, Mating, as reached",
        }
        (tmp / META_FILE).write_text(
            json.dumps(_jsonable(meta), indent=2, sort_keys=True) + "\n", encoding="utf-8"
        )
        if add_files is not None:
            add_files(tmp)
        os.chmod(tmp, 0o755)
        if folder.exists():
            shutil.rmtree(folder)
        os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def _jsonable(x):
    """Plain JSON values: numpy scalars/arrays to Python, NaN/inf to None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def read_meta(folder: str | os.PathLike) -> dict:
    return json.loads((Path(folder) / META_FILE).read_text(encoding="utf-8"))
