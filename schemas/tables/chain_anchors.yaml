name: chain_anchors
description: "Trajectory-chaining anchors (derived/chain_anchors.parquet): one row per pass of an episode by an AR tag, placed on the camera frame nearest to the best-scored detection. T_base_tag is the paper's T_mc: the tag seen from the robot at that frame."
fields:
  - {name: anchor_id, type: int32, description: row number, referenced by chain_matches}
  - {name: episode_id, type: string, description: episode of the pass}
  - {name: tag_id, type: uint32, description: AR marker id}
  - {name: pass_index, type: int32, description: "0-based pass of this tag within the episode (detections more than pass_gap_s apart start a new pass)"}
  - {name: pass_start_ns, type: int64, unit: ns, description: first detection of the pass (log time)}
  - {name: pass_end_ns, type: int64, unit: ns, description: last detection of the pass}
  - {name: n_detections, type: int32, description: detections in the pass}
  - {name: n_inliers, type: int32, description: detections agreeing with the pass consensus in the odom frame (used for the anchor)}
  - {name: t_ns, type: int64, unit: ns, description: log time of the best-scored detection}
  - {name: camera, type: string, description: camera role whose frame_index the anchor refers to}
  - {name: frame_index, type: int32, description: "anchor frame n_c / n_g: frame nearest to t_ns in the frames table of (episode, camera)"}
  - {name: frame_t_ns, type: int64, unit: ns, description: log time of the anchor frame}
  - {name: odom_x, type: float64, unit: m, description: odometry pose x of the anchor frame}
  - {name: odom_y, type: float64, unit: m, description: odometry pose y of the anchor frame}
  - {name: odom_yaw, type: float64, unit: rad, description: odometry yaw of the anchor frame}
  - {name: T_base_tag, type: "fixed_size_list<float64>[16]", description: "T_mc: tag pose in base_link at the anchor frame, 4x4 row-major (robust mean of the inliers in the odom frame, or the best detection)"}
  - {name: tag_x, type: float64, unit: m, description: translation x of T_base_tag}
  - {name: tag_y, type: float64, unit: m, description: translation y of T_base_tag}
  - {name: tag_z, type: float64, unit: m, description: translation z of T_base_tag}
  - {name: distance_m, type: float64, unit: m, description: camera-to-tag distance of the best detection}
  - {name: view_angle_deg, type: float64, unit: deg, description: angle between the tag normal and the direction to the camera (0 = facing)}
  - {name: confidence, type: uint32, description: detector confidence of the best detection}
  - {name: score, type: float64, description: "score of the best detection (distance x view angle x confidence x agreement, in [0, 1])"}
  - {name: spread_m, type: float64, unit: m, description: RMS distance of the inliers' implied tag positions from the pass median (odom frame)}
