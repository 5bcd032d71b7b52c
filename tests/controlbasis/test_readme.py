"""The README's "Write a controller" example runs as printed and does what it says."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pinocchio as pin

README = Path(__file__).resolve().parents[2] / "README.md"


def _snippet() -> str:
    text = README.read_text()
    section = text.split("## Write a controller", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_controller_example_runs_and_converges():
    code = _snippet()
    assert len(code.strip().splitlines()) <= 15
    namespace: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), namespace)
    assert out.getvalue().strip() == "10"
    model, q, target = namespace["model"], namespace["q"], namespace["target"]
    model.update(q)
    T = model.frame_pose("panda_hand_tcp")
    assert np.linalg.norm(T.translation - target.translation) < 1e-3
    assert np.linalg.norm(pin.log3(target.rotation.T @ T.rotation)) < 1e-3
