"""Recordings in and out: one module per file format, plus the pieces the readers share.

Readers give :class:`~fpca.motion.Trial` objects (or arrays) with errors naming file, line and field;
a missing file is always :class:`~fpca.errors.DataNotFoundError`.

- :mod:`~fpca.io.bvh`: BVH motion capture (plain or gzip), skeleton, forward kinematics, writing back;
- :mod:`~fpca.io.arm`: the arm's 4 DOF of a BVH recording; :mod:`~fpca.io.arm_export` writes them back;
- :mod:`~fpca.io.glove_csv`: data-glove CSV exports and their calibration recordings;
  :mod:`~fpca.io.calibration`: the [0, 1] calibration of a glove's sensors;
- :mod:`~fpca.io.west_mat`: the West & Hogan CyberGlove MATLAB cells;
- :mod:`~fpca.io.mcap_bag`: MCAP bags of ROS 2 ``sensor_msgs/msg/JointState`` (one trial per bag);
- :mod:`~fpca.io.curves_csv`: sampled curves (the functional-data reference sets);
- shared: :mod:`~fpca.io.csv_table` (the numeric CSV parser), :mod:`~fpca.io.resample` (fixed-rate
  grids), :mod:`~fpca.io.atomic` (atomic writes).
"""

from fpca.io.arm import ArmJoints, arm_dof, arm_trial, read_arm_trial
from fpca.io.arm_export import motion_with_arm_dof, side_by_side, write_arm_bvh
from fpca.io.atomic import atomic_write_bytes, atomic_write_text, atomic_writer
from fpca.io.bvh import BvhMotion, forward_kinematics, parse_bvh, read_bvh, write_bvh
from fpca.io.calibration import GloveCalibration
from fpca.io.curves_csv import read_curves_csv
from fpca.io.glove_csv import read_glove_calibration, read_glove_csv
from fpca.io.resample import resample_uniform
from fpca.io.west_mat import load_mat_variable, read_west_cell

__all__ = [
    "ArmJoints",
    "BvhMotion",
    "GloveCalibration",
    "arm_dof",
    "arm_trial",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_writer",
    "forward_kinematics",
    "load_mat_variable",
    "motion_with_arm_dof",
    "parse_bvh",
    "read_arm_trial",
    "read_bvh",
    "read_curves_csv",
    "read_glove_calibration",
    "read_glove_csv",
    "read_west_cell",
    "resample_uniform",
    "side_by_side",
    "write_arm_bvh",
    "write_bvh",
]
