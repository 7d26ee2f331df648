name: frames
description: One row per image of each camera, with everything a training sample needs at that instant.
fields:
  - {name: camera, type: string, description: camera role (spherical, fisheye)}
  - {name: frame_index, type: int32, description: 0-based index of the frame within its camera stream}
  - {name: t_ns, type: int64, unit: ns, description: log time of the image}
  - {name: stamp_ns, type: int64, unit: ns, description: header stamp of the image}
  - {name: x, type: float64, nullable: true, unit: m, description: odometry x interpolated at t_ns (null without odometry cover)}
  - {name: y, type: float64, nullable: true, unit: m, description: odometry y interpolated at t_ns}
  - {name: yaw, type: float64, nullable: true, unit: rad, description: odometry yaw interpolated at t_ns (shortest arc)}
  - {name: v, type: float64, nullable: true, unit: m/s, description: forward speed derived from odometry poses}
  - {name: omega, type: float64, nullable: true, unit: rad/s, description: yaw rate derived from odometry poses}
  - {name: scan_index, type: int32, description: row of the nearest scan in the scan table, -1 when none within the tolerance}
  - {name: scan_dt_ns, type: int64, nullable: true, unit: ns, description: scan t_ns minus frame t_ns}
  - {name: bumper_left, type: bool, nullable: true, description: last bumper state at t_ns (null without a bumper)}
  - {name: bumper_right, type: bool, nullable: true, description: last bumper state at t_ns}
  - {name: image_file, type: string, description: MCAP file of the full-size image, relative to the episode directory}
  - {name: image_offset, type: int64, unit: byte, description: offset of the encoded image bytes in image_file (one seek, one read)}
  - {name: image_length, type: int64, unit: byte, description: length of the encoded image bytes}
  - {name: image_format, type: string, description: encoding of the image bytes (jpeg, png)}
  - {name: small_file, type: string, nullable: true, description: MCAP file of the training-size copy (null when not made)}
  - {name: small_offset, type: int64, nullable: true, unit: byte, description: offset of the training-size JPEG bytes}
  - {name: small_length, type: int64, nullable: true, unit: byte, description: length of the training-size JPEG bytes}
