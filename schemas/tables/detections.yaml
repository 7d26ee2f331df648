name: detections
description: >
  Per-sensor person detections of one episode, for inspection: one row per camera box
  (per frame) or LiDAR person candidate (per scan), with its placement and the track it fed.
fields:
  - {name: t_ns, type: int64, unit: ns, description: log time of the camera frame or scan}
  - {name: sensor, type: string, description: "camera role (spherical, fisheye) or scan"}
  - {name: frame_index, type: int32, nullable: true, description: frame of the camera (null for LiDAR rows)}
  - {name: scan_index, type: int32, nullable: true, description: "row of the scan table: the scan itself, or the scan nearest the frame (null when none)"}
  - {name: detector, type: string, description: "ssdlite, hog, yolo, onnx or lidar"}
  - {name: kind, type: string, description: "person (camera box); legs (a leg pair), leg (one leg), body (one wide blob) for LiDAR"}
  - {name: box_u0, type: float32, nullable: true, unit: px, description: "box left (panoramas may give < 0 or >= W across the seam)"}
  - {name: box_v0, type: float32, nullable: true, unit: px, description: box top}
  - {name: box_u1, type: float32, nullable: true, unit: px, description: box right}
  - {name: box_v1, type: float32, nullable: true, unit: px, description: box bottom}
  - {name: score, type: float32, unit: "1", description: "detector score in [0, 1]"}
  - {name: bearing, type: float64, unit: rad, description: bearing in base_link (from the camera for boxes), counter-clockwise from forward}
  - {name: range, type: float64, nullable: true, unit: m, description: horizontal range from the sensor (null when it could not be placed)}
  - {name: range_source, type: string, description: "lidar (LiDAR row), lidar_cluster, lidar_beams, ground (floor under the box), or none"}
  - {name: x_base, type: float64, nullable: true, unit: m, description: position x in base_link}
  - {name: y_base, type: float64, nullable: true, unit: m, description: position y in base_link}
  - {name: x, type: float64, nullable: true, unit: m, description: position x in the odom frame (base_link without odometry)}
  - {name: y, type: float64, nullable: true, unit: m, description: position y in the odom frame}
  - {name: track_id, type: int32, nullable: true, description: track this detection updated (null when it fed no kept track)}
