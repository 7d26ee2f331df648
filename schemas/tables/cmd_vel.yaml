name: cmd_vel
description: Velocity commands (geometry_msgs/Twist or TwistStamped) when the recording has them.
fields:
  - {name: t_ns, type: int64, unit: ns, description: log time}
  - {name: stamp_ns, type: int64, nullable: true, unit: ns, description: header stamp (null for an unstamped Twist)}
  - {name: linear_x, type: float64, unit: m/s, description: commanded forward velocity}
  - {name: linear_y, type: float64, unit: m/s, description: commanded lateral velocity}
  - {name: angular_z, type: float64, unit: rad/s, description: commanded yaw rate}
