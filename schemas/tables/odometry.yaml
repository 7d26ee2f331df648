name: odometry
description: Wheel odometry at its native rate, in the odometry frame (REP-103), one row per message.
fields:
  - {name: t_ns, type: int64, unit: ns, description: log time (recorder clock)}
  - {name: stamp_ns, type: int64, unit: ns, description: header stamp}
  - {name: x, type: float64, unit: m, description: position x in the odom frame}
  - {name: y, type: float64, unit: m, description: position y in the odom frame}
  - {name: z, type: float64, unit: m, description: position z in the odom frame}
  - {name: yaw, type: float64, unit: rad, description: heading, counter-clockwise from odom x}
  - {name: twist_vx, type: float64, unit: m/s, description: twist linear x in the child (base) frame, as recorded}
  - {name: twist_vy, type: float64, unit: m/s, description: twist linear y in the child frame, as recorded}
  - {name: twist_wz, type: float64, unit: rad/s, description: twist angular z, as recorded}
