"""The examples run headless and end with a checked outcome (short, run in CI)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name: str):
    path = EXAMPLES / f"{name}.py"
    if not path.is_file():
        pytest.skip(f"{path.name} not present")
    spec = importlib.util.spec_from_file_location(f"example_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_annular_snap_example_succeeds(tmp_path, capsys):
    mod = _load("annular_snap")
    assert mod.main(["--out", str(tmp_path / "annular")]) == 0
    out = capsys.readouterr().out
    assert "outcome (ground truth): SUCCESS" in out
    assert (tmp_path / "annular" / "R_Torques.dat").is_file()


@pytest.mark.slow
def test_panda_runs_the_pivot_templates(capsys):
    """The Panda (example-robot-data) runs the same automaton and templates: it reaches the
    start pose by the QP pose controller, makes contact (Fx_S > 9 N) and pivots until the
    near hooks load (My_S > 0.6 N m). Known limit, reported: with the HIRO gains its Snap
    does not complete (the outcome line is the ground truth, checked here as printed)."""
    mod = _load("panda_snap")
    code = mod.main([])
    out = capsys.readouterr().out
    assert "('Approach', 0.0), ('Rotation'" in out and "('Snap'" in out
    assert ("SUCCESS" in out) == (code == 0)
