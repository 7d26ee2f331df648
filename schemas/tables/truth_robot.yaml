name: truth_robot
description: >
  Synthetic ground truth: the robot's true planar pose in the world frame at every
  odometry header stamp of a `huron-data synth` episode (OUT/episode_XXX.truth/robot.parquet).
fields:
  - {name: t_ns, type: int64, unit: ns, description: "odometry header stamp (sensor time, not log time)"}
  - {name: x, type: float64, unit: m, description: "base_link x in the world frame"}
  - {name: y, type: float64, unit: m, description: "base_link y in the world frame"}
  - {name: yaw, type: float64, unit: rad, description: "base_link yaw in the world frame, [-pi, pi)"}
  - {name: v, type: float64, unit: m/s, description: "true forward speed (negative while backing up)"}
  - {name: omega, type: float64, unit: rad/s, description: "true yaw rate"}
  - {name: bumper, type: bool, description: "a bumper is pressed (left or right)"}
  - {name: bumper_left, type: bool, description: "left bumper pressed"}
  - {name: bumper_right, type: bool, description: "right bumper pressed"}
  - {name: mode, type: string, description: "controller mode: follow, pressed, backup, rotate (help-and-rescue)"}
