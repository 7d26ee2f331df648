# Format of a topic-role profile (schemas/profiles/*.yaml), checked by huron_data.readers.load_profile.
name: {type: string, required: false, default: "file stem"}
description: {type: string, required: false}
require_any: {type: "list of role names", required: false, doc: "a recording that binds none of them is an error"}
roles:
  type: "mapping role name -> role"
  required: true
  role:
    kind: {type: string, required: true, one_of: [camera, camera_info, scan, odometry, bumper, ar_detections, twist, tf, other],
          doc: "other: a role only an extension's role writer knows"}
    topics: {type: "list of topic names (start with /)", required: true, doc: "candidate names, preferred first"}
    types: {type: "non-empty list of pkg/msg/Type (or pkg/Type)", required: true}
    required: {type: bool, default: false}
    by_type: {type: "bool or list of types", default: true, doc: "allow binding a topic of an accepted type (or of the listed ones) under another name"}
    description: {type: string, required: false}
cameras:
  type: "mapping camera role -> intrinsics"
  required: false
  camera:
    model: {one_of: [dual_fisheye, equirectangular, equidistant, pinhole], required: true}
    width: {type: "positive int", required: true, doc: "nominal; convert records the images' own size"}
    height: {type: "positive int", required: true}
    frame_id: {type: string, required: true}
    mount_height_m: {type: number, required: false, doc: "camera height above the floor (ground-plane ranges)"}
    lenses:
      type: "list of lenses, dual_fisheye only (docs/CAMERAS.md)"
      item: {name: string, cx: "fraction of width", cy: "fraction of height", rx: "radius at fov/2, fraction of width",
             ry: "radius at fov/2, fraction of height", fov_deg: "number, default 190",
             projection: "equidistant (default) | equisolid | stereographic",
             yaw_deg: "lens axis about z of frame_id: 0 = +x, 180 = -x", pitch_deg: number, roll_deg: number}
    occlusions:
      type: "list, dual_fisheye only: pixels that see the robot, not the scene"
      item: {lens: "lens name", what: string, polygon: "[[u, v], ...] fractions of the image"}
    other keys: "model parameters (fov_deg, fx, fy, cx, cy), passed through"
extrinsics:
  type: "list of transforms T_parent_child, used when a recording has no /tf_static"
  item: {parent: string, child: string, xyz: "3 numbers, m", rpy: "3 numbers, rad (or) quat: 4 numbers x y z w"}
ar_detections: {type: mapping, doc: "frame_id: frame of AlvarMarkers poses unless the message header names one"}
odometry: {type: mapping, required: false, doc: "tf_frames: [parent, child] of the transforms that are the odometry when it is bound to /tf (default [odom, base_link])"}
datasets: {type: mapping, required: false, doc: "format: rlds | lerobot, names: [dataset names]: episode datasets convert reads with this profile without --profile"}
