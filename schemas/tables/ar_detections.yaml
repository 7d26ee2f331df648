name: ar_detections
description: AR-tag detections, one row per marker of each AlvarMarkers message. T_sensor_tag in the frame the detector published in (usually the camera optical frame), T_base_tag after the sensor extrinsics.
fields:
  - {name: t_ns, type: int64, unit: ns, description: log time of the AlvarMarkers message}
  - {name: stamp_ns, type: int64, unit: ns, description: stamp of the marker pose (falls back to the message stamp)}
  - {name: frame_id, type: string, description: frame of the sensor pose}
  - {name: tag_id, type: uint32, description: marker id}
  - {name: confidence, type: uint32, description: detector confidence as published}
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
