name: episodes
description: One row per complete episode (one source recording).
fields:
  - {name: episode_id, type: string, description: stable id, the episode's directory name}
  - {name: sources, type: list<string>, description: source file names (a split recording has several)}
  - {name: start_ns, type: int64, unit: ns, description: first log time}
  - {name: end_ns, type: int64, unit: ns, description: last log time}
  - {name: duration_s, type: float64, unit: s, description: end minus start}
  - {name: distance_m, type: float64, unit: m, description: path length of the odometry (0 without odometry)}
  - {name: n_odometry, type: int64, description: odometry messages}
  - {name: n_scan, type: int64, description: scan messages}
  - {name: n_bumper, type: int64, description: bumper messages}
  - {name: n_ar_detections, type: int64, description: AR marker detections (rows of ar_detections)}
  - {name: n_cmd_vel, type: int64, description: velocity commands}
  - {name: n_actions, type: int64, description: action rows (episode datasets, RLDS / LeRobot; 0 for recordings)}
  - {name: n_frames, type: "map<string, int64>", description: frames per camera (camera role -> frames)}
  - {name: environment, type: string, nullable: true, description: label environment (from the labels option or the sidecar)}
  - {name: subset, type: string, nullable: true, description: "label subset, e.g. interaction-enriched or naive"}
  - {name: labels_json, type: string, description: all labels as a JSON object}
