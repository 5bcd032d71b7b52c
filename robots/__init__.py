"""robots: our HIRO URDF, parametric snap parts, and the PyBullet world with a wrist F/T sensor
and ground truth of snap engagement.

Public API (see each module's docstring for frames, units and sign conventions):
- `robots.hiro`: `hiro_urdf_path()`, `robot_urdf_path(name)`, `JOINT_NAMES`,
  `RARM_JOINT_NAMES`, `Q_INIT`, frame names (`R_WRIST_FT_FRAME`, `R_TOOL_FRAME`, ...),
  `FEMALE_FRAME_IN_WAIST`, `TCP_IN_RARM_LINK5`.
- `robots.kinematics.HiroKinematics`: Pinocchio FK / IK of any frame.
- `robots.parts`: `CoverTrayParams` (1/2/4 cantilever snaps), `write_part_urdfs`.
- `robots.annular`: `AnnularCapParams` (round cap with a ring bead, same generator).
- `robots.snaps`: `HookProfile`, `HookSite`, `CatchSpec`, `SnapParameterError`.
- `robots.world`: `SnapWorld`, `WorldConfig`.
- `robots.trials`: `run_straight_insertion`, `insertion_signature`.
"""
