"""Snap parts: parameter validation (clear errors naming the parameter), 1/2/4 snaps, URDFs."""

from __future__ import annotations

import dataclasses
import os
import stat

import pybullet as p
import pytest

from robots.parts import CoverTrayParams, female_urdf_text, male_urdf_text, write_part_urdfs
from robots.snaps import HookProfile, SnapParameterError
from robots.trials import StraightInsertion, insertion_signature, run_straight_insertion
from robots.world import SnapWorld


@pytest.mark.parametrize("hook_kw, name", [
    ({"stiffness_N_per_mm": -1.0}, "stiffness_N_per_mm"),
    ({"undercut_mm": 1.5}, "undercut_mm"),          # 1.38 mm needed > 1.0 mm travel
    ({"undercut_mm": 0.1}, "undercut_mm"),          # below the clearance: never catches
    ({"lead_in_deg": 85.0}, "lead_in_deg"),
    ({"retention_deg": 30.0}, "retention_deg"),
    ({"damping_ratio": -0.1}, "damping_ratio"),
    ({"mass_kg": 0.0}, "mass_kg"),
    ({"joint": "ball"}, "joint"),
    ({"spring": "magic"}, "spring"),
    ({"beam_length_mm": float("nan")}, "beam_length_mm"),
])
def test_bad_hook_parameters_name_the_parameter(hook_kw, name):
    with pytest.raises(SnapParameterError, match=f"^{name}:"):
        CoverTrayParams(hook=HookProfile(**hook_kw)).validate()


@pytest.mark.parametrize("kw, name", [
    ({"snap_count": 3}, "snap_count"),
    ({"pocket_depth_mm": 0.5}, "pocket_depth_mm"),
    ({"pocket_width_mm": 5.0}, "pocket_width_mm"),
    ({"friction": -0.2}, "friction"),
    ({"snap_pitch_mm": 80.0}, "snap_pitch_mm"),
])
def test_bad_part_parameters_name_the_parameter(kw, name):
    with pytest.raises(SnapParameterError, match=f"^{name}:"):
        CoverTrayParams(**kw).validate()


def test_missing_mesh_is_a_clear_error(tmp_path):
    missing = tmp_path / "nope" / "cover.obj"
    with pytest.raises(FileNotFoundError, match="visual_mesh: mesh file not found: .*cover.obj"):
        write_part_urdfs(tmp_path / "out", CoverTrayParams(visual_mesh=str(missing)))
    assert not (tmp_path / "out" / "male_part.urdf").exists()      # nothing half-written


def test_generation_is_deterministic_and_loads(tmp_path):
    t = CoverTrayParams()
    assert male_urdf_text(t) == male_urdf_text(dataclasses.replace(t))
    files = write_part_urdfs(tmp_path, t)
    mask = os.umask(0)
    os.umask(mask)
    for f in (files.male_urdf, files.female_urdf):     # the usual mode, not mkstemp's 0600
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~mask
    cid = p.connect(p.DIRECT)
    try:
        hand = p.loadURDF(str(files.male_urdf), physicsClientId=cid)
        tray = p.loadURDF(str(files.female_urdf), useFixedBase=True, physicsClientId=cid)
        names = [p.getJointInfo(hand, j, physicsClientId=cid)[1].decode()
                 for j in range(p.getNumJoints(hand, physicsClientId=cid))]
        assert sum(n.startswith("hook") for n in names) == 4
        assert len(p.getCollisionShapeData(tray, -1, physicsClientId=cid)) == len(
            t.female_collision_boxes())
    finally:
        p.disconnect(cid)
    assert "tray" in female_urdf_text(t)


@pytest.mark.parametrize("n", [1, 2])
def test_fewer_snaps_engage_with_a_smaller_peak(n):
    w = SnapWorld(CoverTrayParams(snap_count=n))
    log = run_straight_insertion(w, StraightInsertion(hold_s=0.2))
    w.close()
    s = insertion_signature(log)
    assert s["engaged_final"] and s["released"]
    assert 5.0 * n < s["peak_N"] < 15.0 * n                # ~10.8 N per snap (4 snaps: 43 N)
    assert s["crest_drop_N_per_s"] > 1000.0
