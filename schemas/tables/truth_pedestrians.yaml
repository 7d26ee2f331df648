name: truth_pedestrians
description: >
  Synthetic ground truth: every pedestrian present at each spherical camera header
  stamp of a `huron-data synth` episode (OUT/episode_XXX.truth/pedestrians.parquet).
fields:
  - {name: t_ns, type: int64, unit: ns, description: "spherical camera header stamp"}
  - {name: ped_id, type: int32, description: "pedestrian id, unique within the episode"}
  - {name: x, type: float64, unit: m, description: "position (body centre on the floor) in the world frame"}
  - {name: y, type: float64, unit: m, description: "position in the world frame"}
  - {name: vx, type: float64, unit: m/s, description: "velocity in the world frame"}
  - {name: vy, type: float64, unit: m/s, description: "velocity in the world frame"}
  - {name: heading, type: float64, unit: rad, description: "body facing direction in the world frame"}
  - {name: state, type: string, description: "walking or standing (desired speed 0)"}
  - {name: kind, type: string, description: "behaviour: oncoming, same_direction, crossing, standing"}
  - {name: height, type: float64, unit: m, description: "body height (top of the head)"}
