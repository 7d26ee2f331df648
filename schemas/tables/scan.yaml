name: scan
description: 2D LiDAR scans at their native rate. Ranges are kept as recorded, NaN and inf included; a beam is valid where range_min <= r <= range_max.
fields:
  - {name: t_ns, type: int64, unit: ns, description: log time}
  - {name: stamp_ns, type: int64, unit: ns, description: header stamp (time of the first beam)}
  - {name: angle_min, type: float32, unit: rad, description: angle of the first beam in the scan frame}
  - {name: angle_increment, type: float32, unit: rad, description: angle between beams}
  - {name: time_increment, type: float32, unit: s, description: time between beams}
  - {name: range_min, type: float32, unit: m, description: minimum valid range}
  - {name: range_max, type: float32, unit: m, description: maximum valid range}
  - {name: ranges, type: "fixed_size_list<float32>[*]", unit: m, description: one range per beam; the size is fixed per episode}
