# MoveIt's joint_limits.yaml for the UR5 of MotionBenchMaker's spherized URDF (whose own velocity limit is 0.5 rad/s
# and which carries no acceleration or jerk limit): 180 °/s per joint, Universal Robots' UR5 datasheet; acceleration
# 10 rad/s² and jerk 100 rad/s³ per joint, the values benchmarks/bench_ruckig.py uses for the UR5 (UR publishes
# neither). Used by benchmarks/bench_cells.py --limits.
joint_limits:
  shoulder_pan_joint:
    has_velocity_limits: true
    max_velocity: 3.14159
    has_acceleration_limits: true
    max_acceleration: 10.0
    has_jerk_limits: true
    max_jerk: 100.0
  shoulder_lift_joint:
    has_velocity_limits: true
    max_velocity: 3.14159
    has_acceleration_limits: true
    max_acceleration: 10.0
    has_jerk_limits: true
    max_jerk: 100.0
  elbow_joint:
    has_velocity_limits: true
    max_velocity: 3.14159
    has_acceleration_limits: true
    max_acceleration: 10.0
    has_jerk_limits: true
    max_jerk: 100.0
  wrist_1_joint:
    has_velocity_limits: true
    max_velocity: 3.14159
    has_acceleration_limits: true
    max_acceleration: 10.0
    has_jerk_limits: true
    max_jerk: 100.0
  wrist_2_joint:
    has_velocity_limits: true
    max_velocity: 3.14159
    has_acceleration_limits: true
    max_acceleration: 10.0
    has_jerk_limits: true
    max_jerk: 100.0
  wrist_3_joint:
    has_velocity_limits: true
    max_velocity: 3.14159
    has_acceleration_limits: true
    max_acceleration: 10.0
    has_jerk_limits: true
    max_jerk: 100.0
