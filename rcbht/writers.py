"""Writers for the original's output files (spec Appendix A) and the JSON of all layers.

Each ``format_*`` function returns the exact text the original writes (byte for byte, given
the same matrix).  Sections: A.1/A.2 primitives and compositions, A.3/A.4 behaviours.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rcbht.labels import gradient_name
from rcbht.profiles import Profile

_MC_LETTERS = {1: "a", 2: "i", 3: "d", 4: "k", 5: "pc", 6: "nc", 7: "c", 8: "u", 9: "n"}
_LLB_LETTERS = {1: "FX", 2: "CT", 3: "PS", 4: "PL", 5: "AL", 6: "SH", 7: "U", 8: "N"}


def _mc_letter(code: float) -> str:
    """``actionInt2actionLbl``: MC class code -> letters; any other value prints ``z``."""
    return _MC_LETTERS.get(int(code), "z") if float(code).is_integer() else "z"


# ------------------------------------------------------------------------------------------
# Atomic file output


def _usual_file_mode() -> int:
    """The mode ``open()`` would give a new file (0o666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def write_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename, so
    a reader never sees a half-written file; parent folders are created.  The file gets the
    usual mode (mkstemp's 0600 is not meant for output others read)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="ascii", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, _usual_file_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def save_figure_atomic(fig, path: str | os.PathLike, dpi: int = 100) -> Path:
    """Save a matplotlib figure as PNG like :func:`write_atomic` (temporary file, rename, usual
    mode, parent folders created) and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi)
        os.chmod(tmp, _usual_file_mode())
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return path


def write_json_atomic(path: str | os.PathLike, obj) -> Path:
    """:func:`write_atomic` of ``obj`` as plain JSON (indent 1, ASCII, final newline): the
    format of the model files."""
    return write_atomic(path, json.dumps(obj, indent=1) + "\n")


def output_name(kind: str, axis: str, arm: str = "R") -> str:
    """Relative path of one of the original's files: ``Segments/Segement_Fx.txt`` (sic),
    ``Composites/Composites_Fx.txt``, ``llBehaviors/llBehaviors_Fx.txt``; the left arm gets
    ``_L`` before ``.txt`` (Appendix A)."""
    stems = {"segments": ("Segments", "Segement"), "composites": ("Composites", "Composites"),
             "llbehaviors": ("llBehaviors", "llBehaviors")}
    folder, stem = stems[kind]
    suffix = "_L" if arm == "L" else ""
    return f"{folder}/{stem}_{axis}{suffix}.txt"


# ------------------------------------------------------------------------------------------
# A.1 Segments, A.2 Composites


def format_segments(raw: np.ndarray, drop_first_iteration: bool) -> str:
    """``Segement_<Axis>.txt`` (Appendix A.1) for the raw (pre-clean-up) ``statData`` (m x 7).

    ``drop_first_iteration`` reproduces E-1 (profile ``rcbht-2016``): on a fresh run the
    original deletes block 1 when it writes block 2, so a file with more than one block starts
    at ``Iteration : 2``."""
    rows = np.asarray(raw, dtype=float).reshape(-1, 7).tolist()
    first = 2 if drop_first_iteration and len(rows) > 1 else 1
    parts = []
    for i in range(first, len(rows) + 1):
        avg, mx, mn, start, finish, grad, lbl = rows[i - 1]
        parts.append(
            f"Iteration : {i}\nAverage   : {avg:.5f}\nMax Val   : {mx:.5f}\n"
            f"Min Val   : {mn:.5f}\nStart     : {start:.5f}\nFinish    : {finish:.5f}\n"
            f"Gradient  : {grad:.5f}\nGrad Label: {gradient_name(lbl)}  \n\n")
    return "".join(parts)


def format_composites(motcomps: np.ndarray) -> str:
    """``Composites_<Axis>.txt`` (Appendix A.2) for a final ``motComps`` (m x 11)."""
    parts = []
    for i, row in enumerate(np.asarray(motcomps, dtype=float).reshape(-1, 11).tolist(), 1):
        parts.append(
            f"Iteration     : {i}\nLabel         : {_mc_letter(row[0])}\n"
            f"Average Val   : {row[1]:.5f}\nRMS Val       : {row[2]:.5f}\n"
            f"Amplitude Val : {row[3]:.5f}\nLabel 1       : {gradient_name(row[4])}\n"
            f"Label 2       : {gradient_name(row[5])}\nt1Start       : {row[6]:.5f}\n"
            f"t1End         : {row[7]:.5f}\nt2Start       : {row[8]:.5f}\n"
            f"t2End         : {row[9]:.5f}\ntAvgIndex     : {row[10]:.5f}\n\n")
    return "".join(parts)


def write_segments(folder: str | os.PathLike, axis: str, raw: np.ndarray, profile: Profile,
                   arm: str = "R") -> Path:
    """Write ``<folder>/Segments/Segement_<Axis>[_L].txt`` as a fresh run of the original
    (E-1 under ``profile.segments_writer_drops_first``)."""
    text = format_segments(raw, profile.segments_writer_drops_first)
    return write_atomic(Path(folder) / output_name("segments", axis, arm), text)


def write_composites(folder: str | os.PathLike, axis: str, motcomps: np.ndarray,
                     arm: str = "R") -> Path:
    """Write ``<folder>/Composites/Composites_<Axis>[_L].txt``."""
    return write_atomic(Path(folder) / output_name("composites", axis, arm),
                        format_composites(motcomps))


# ------------------------------------------------------------------------------------------
# A.3 llBehaviors, A.4 hlBehaviors

_LLB_FIELDS = (
    ("averageVal1   ", 1), ("averageVal2   ", 2), ("AVG_MAG_VAL   ", 3),
    ("rmsVal1       ", 4), ("rmsVal2       ", 5), ("AVG_RMS_Val   ", 6),
    ("amplitudeVal1 ", 7), ("amplitudeVal2 ", 8), ("AVG_AMP_VAL   ", 9),
)
_LLB_TIMES = (("t1Start       ", 12), ("t1End         ", 13), ("t2Start       ", 14),
              ("t2End         ", 15), ("tAvgIndex     ", 16))


def format_llbehaviors(llbs: np.ndarray) -> str:
    """``llBehaviors_<Axis>.txt`` (Appendix A.3) for a final ``llbehStruc`` (m x 17)."""
    parts: list[str] = []
    for i, row in enumerate(np.asarray(llbs, dtype=float).reshape(-1, 17).tolist(), 1):
        lines = [f"Iteration     : {i}", f"CompLabel     : {_LLB_LETTERS.get(int(row[0]), '')}"]
        lines += [f"{name}: {row[col]:.5f}" for name, col in _LLB_FIELDS]
        lines += [f"Label 1       : {_mc_letter(row[10])}",
                  f"Label 2       : {_mc_letter(row[11])}"]
        lines += [f"{name}: {row[col]:.5f}" for name, col in _LLB_TIMES]
        parts.append("\n".join(lines) + "\n\n")
    return "".join(parts)


def format_hlbehaviors(vector: Sequence[int]) -> str:
    """``hlBehaviors.txt`` (Appendix A.4): ``%d\\t`` per state, no newline; empty for >= 5."""
    if len(vector) >= 5:
        return ""
    return "".join(f"{int(v)}\t" for v in vector)


# ------------------------------------------------------------------------------------------
# A whole trial: Segments/, Composites/, llBehaviors/, hlBehaviors/, rcbht.json


def taxonomy_files(taxonomy) -> dict[str, str]:
    """Relative path -> text of every file of a trial's output folder (``rcbht.json`` included).

    ``taxonomy`` is a :class:`rcbht.taxonomy.Taxonomy`; the left arm gets ``_L`` names."""
    import json

    arm = taxonomy.trial.arm
    drop_first = taxonomy.profile.segments_writer_drops_first
    files: dict[str, str] = {}
    for axis, ax in taxonomy.axes.items():
        files[output_name("segments", axis, arm)] = format_segments(ax.raw_primitives,
                                                                    drop_first)
        files[output_name("composites", axis, arm)] = format_composites(ax.compositions)
        files[output_name("llbehaviors", axis, arm)] = format_llbehaviors(ax.llbs)
    # Like the original, no hlBehaviors file when the HLB layer could not run (E-33).
    if taxonomy.hlb is not None:
        suffix = "_L" if arm == "L" else ""
        files[f"hlBehaviors/hlBehaviors{suffix}.txt"] = format_hlbehaviors(taxonomy.hlb)
    files["rcbht.json"] = json.dumps(taxonomy.to_json(), indent=1) + "\n"
    return files


def write_taxonomy(taxonomy, out_dir: str | os.PathLike, *, plot: bool = False) -> Path:
    """Write a trial's output folder ``out_dir`` (see :func:`taxonomy_files`; with ``plot``
    also ``rcbht.png``) atomically: everything goes to a temporary sibling folder, which then
    replaces ``out_dir`` (an existing ``out_dir`` is replaced whole).  Returns ``out_dir``."""
    import shutil

    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".tmp", dir=out_dir.parent))
    try:
        for rel, text in taxonomy_files(taxonomy).items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(path, "w", encoding="ascii", newline="") as fh:
                fh.write(text)
        if plot:
            from rcbht.plot import plot_taxonomy

            plot_taxonomy(taxonomy, tmp / "rcbht.png")
        if out_dir.exists():
            old = out_dir.with_name(f".{out_dir.name}.{os.getpid()}.old")
            os.replace(out_dir, old)
            os.replace(tmp, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir
