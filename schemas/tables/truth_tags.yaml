name: truth_tags
description: >
  Synthetic ground truth: AR tag (long-term anchor) poses T_world_tag, ar_track_alvar
  convention (z out of the wall, y up, x to the right seen from the front)
  (OUT/episode_XXX.truth/tags.parquet; identical in every episode).
fields:
  - {name: tag_id, type: int32, description: "marker id as published in ar_track_alvar_msgs/AlvarMarker.id"}
  - {name: x, type: float64, unit: m, description: "tag centre in the world frame"}
  - {name: y, type: float64, unit: m, description: "tag centre in the world frame"}
  - {name: z, type: float64, unit: m, description: "tag centre height above the floor"}
  - {name: qx, type: float64, description: "orientation quaternion x (world <- tag)"}
  - {name: qy, type: float64, description: "orientation quaternion y"}
  - {name: qz, type: float64, description: "orientation quaternion z"}
  - {name: qw, type: float64, description: "orientation quaternion w (>= 0)"}
  - {name: size, type: float64, unit: m, description: "edge length of the black square"}
  - {name: family, type: string, description: "tag family (huron_data.processors.tags.families name, e.g. apriltag_36h11); the cv2.aruco dictionary whose marker tag_id is printed"}
