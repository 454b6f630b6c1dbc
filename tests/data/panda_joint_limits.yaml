# MoveIt's joint_limits.yaml for the Franka Emika Panda, in the format of panda_moveit_config (moveit_resources),
# with Franka's published joint limits (Franka Control Interface documentation, "Robot and interface
# specifications": q̇max, q̈max, q⃛max, τmax). Used by tests/unit/io/test_moveit.py and problem/test_bind.py.
default_velocity_scaling_factor: 0.1
default_acceleration_scaling_factor: 0.1
joint_limits:
  panda_finger_joint1:  # not in the arm's chain (the fingers are locked): read and ignored
    has_velocity_limits: true
    max_velocity: 0.2
    has_acceleration_limits: false
    max_acceleration: 0
  panda_joint1: &shoulder
    has_velocity_limits: true
    max_velocity: 2.175
    has_acceleration_limits: true
    max_acceleration: 15.0
    has_jerk_limits: true
    max_jerk: 7500.0
    has_effort_limits: true
    max_effort: 87.0
  panda_joint2:
    <<: *shoulder
    max_acceleration: 7.5
    max_jerk: 3750.0
  panda_joint3:
    <<: *shoulder
    max_acceleration: 10.0
    max_jerk: 5000.0
  panda_joint4:
    <<: *shoulder
    max_acceleration: 12.5
    max_jerk: 6250.0
  panda_joint5:
    has_velocity_limits: true
    max_velocity: 2.61
    has_acceleration_limits: true
    max_acceleration: 15.0
    has_jerk_limits: true
    max_jerk: 7500.0
    has_effort_limits: true
    max_effort: 12.0
  panda_joint6: &wrist
    has_velocity_limits: true
    max_velocity: 2.61
    has_acceleration_limits: true
    max_acceleration: 20.0
    has_jerk_limits: true
    max_jerk: 10000.0
    has_effort_limits: true
    max_effort: 12.0
  panda_joint7: *wrist
