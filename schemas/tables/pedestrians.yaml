name: pedestrians
description: Pedestrian trajectories of one episode, one row per track per tracked instant (smoothed), positions in the odometry frame.
fields:
  - {name: track_id, type: int32, description: track id, unique within the episode}
  - {name: t_ns, type: int64, unit: ns, description: time (log clock), at the camera frame / scan times used for tracking}
  - {name: x, type: float64, unit: m, description: position x in the odom frame}
  - {name: y, type: float64, unit: m, description: position y in the odom frame}
  - {name: vx, type: float64, unit: m/s, description: velocity x in the odom frame}
  - {name: vy, type: float64, unit: m/s, description: velocity y in the odom frame}
  - {name: source, type: string, description: "what supported this instant: camera, lidar, fused, or predicted (no detection, track coasting)"}
  - {name: frame_index, type: int32, nullable: true, description: frame of the detection camera at this instant (null when none)}
  - {name: box_u0, type: float32, nullable: true, unit: px, description: detection box left in the camera image}
  - {name: box_v0, type: float32, nullable: true, unit: px, description: detection box top}
  - {name: box_u1, type: float32, nullable: true, unit: px, description: detection box right}
  - {name: box_v1, type: float32, nullable: true, unit: px, description: detection box bottom}
  - {name: distance, type: float64, unit: m, description: distance to the robot (base_link) at t_ns}
  - {name: bearing, type: float64, unit: rad, description: bearing in base_link, counter-clockwise from forward}
