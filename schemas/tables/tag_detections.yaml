name: tag_detections
description: >
  Fiducial tags found in a camera's stored images by `huron-data tags` (episodes/<id>/tag_detections.parquet),
  one row per tag per frame. The pose columns are those of ar_detections (T_sensor_tag in the camera's frame,
  T_base_tag after its extrinsics), so chaining and the topological graph read either table; the rest say how
  each tag was found: camera, frame, family, the edge length used, the corners and the fit.
fields:
  - {name: t_ns, type: int64, unit: ns, description: log time of the image}
  - {name: stamp_ns, type: int64, unit: ns, description: header stamp of the image}
  - {name: frame_id, type: string, description: "the camera's frame (optical axes for pinhole and fisheye cameras, REP-103 axes for a dual fisheye)"}
  - {name: tag_id, type: uint32, description: tag id in its family}
  - {name: confidence, type: uint32, description: "the tag's shortest side in the image, in pixels (bigger tags give better poses)"}
  - {name: sx, type: float64, unit: m, description: tag position x in frame_id}
  - {name: sy, type: float64, unit: m, description: tag position y in frame_id}
  - {name: sz, type: float64, unit: m, description: tag position z in frame_id}
  - {name: sqx, type: float64, description: tag orientation quaternion x in frame_id}
  - {name: sqy, type: float64, description: quaternion y}
  - {name: sqz, type: float64, description: quaternion z}
  - {name: sqw, type: float64, description: quaternion w}
  - {name: bx, type: float64, nullable: true, unit: m, description: tag position x in base_link (null when frame_id has no known extrinsics)}
  - {name: by, type: float64, nullable: true, unit: m, description: tag position y in base_link}
  - {name: bz, type: float64, nullable: true, unit: m, description: tag position z in base_link}
  - {name: bqx, type: float64, nullable: true, description: tag orientation quaternion x in base_link}
  - {name: bqy, type: float64, nullable: true, description: quaternion y}
  - {name: bqz, type: float64, nullable: true, description: quaternion z}
  - {name: bqw, type: float64, nullable: true, description: quaternion w}
  - {name: camera, type: string, description: camera role whose images were searched}
  - {name: frame_index, type: int32, description: the frame's index in that camera's stream (frames table)}
  - {name: family, type: string, description: "tag family, e.g. apriltag_36h11, aruco_5x5_1000"}
  - {name: size_m, type: float64, unit: m, description: edge length of the tag's black square used for the pose}
  - {name: corners, type: "fixed_size_list<float64>[8]", unit: px, description: "u0 v0 .. u3 v3: top-left, top-right, bottom-right, bottom-left corner as printed, in the stored image's pixels (pixel i spans [i, i+1))"}
  - {name: reprojection_px, type: float32, unit: px, description: RMS distance of the corners from the posed tag's corners projected through the camera model}
  - {name: ambiguity, type: float32, description: "reprojection error of the chosen pose over the other IPPE solution's (near 1: the tag's tilt is ambiguous)"}
  - {name: second_pass, type: bool, description: found by the second decoding pass (quads the aruco detector rejected)}
