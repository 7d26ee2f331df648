# Topic roles of the HuRoN robot (SACSoN). Format: schemas/profile.schema.yaml.
name: huron
description: >
  HuRoN: RICOH THETA S spherical camera, 170 degree fisheye, 2D LiDAR, wheel odometry,
  Create bumper, ar_track_alvar tags. All roles are optional; a recording needs at least
  one of require_any.
require_any: [odometry, scan, spherical, fisheye]
roles:
  spherical:
    kind: camera
    topics: [/theta/image/compressed, /spherical/image/compressed, /camera/spherical/compressed,
             /theta/image_raw/compressed, /theta/image, /theta/image_raw, /spherical/image]
    types: [sensor_msgs/msg/CompressedImage, sensor_msgs/msg/Image]
    required: false
    by_type: true
  fisheye:
    kind: camera
    topics: [/fisheye_image/compressed, /fisheye/image/compressed, /camera/fisheye/compressed,
             /fisheye_image, /fisheye/image_raw]
    types: [sensor_msgs/msg/CompressedImage, sensor_msgs/msg/Image]
    required: false
    by_type: true
  scan:
    kind: scan
    topics: [/scan, /base_scan, /laser/scan]
    types: [sensor_msgs/msg/LaserScan]
    required: false
    by_type: true
  odometry:
    kind: odometry
    topics: [/odometry, /odom, /wheel_odom, /encoder]
    types: [nav_msgs/msg/Odometry]
    required: false
    by_type: true
  bumper:
    kind: bumper
    topics: [/bumper]
    types: [ca_msgs/msg/Bumper, create_msgs/msg/Bumper]
    required: false
    by_type: true
  ar_detections:
    kind: ar_detections
    topics: [/ar_pose_marker]
    types: [ar_track_alvar_msgs/msg/AlvarMarkers]
    required: false
    by_type: true
  cmd_vel:
    kind: twist
    # commands are found by name only: many robots publish several Twist topics
    # (muxer inputs, teleop, controller outputs) and a measured velocity is not a command
    topics: [/cmd_vel, /husky/cmd_vel, /mobile_base/commands/velocity, /cmd_vel_mux/input/navi, /turtle1/cmd_vel]
    types: [geometry_msgs/msg/Twist, geometry_msgs/msg/TwistStamped]
    required: false
    by_type: false
  tf:
    kind: tf
    topics: [/tf]
    types: [tf2_msgs/msg/TFMessage, tf/msg/tfMessage]
    required: false
    by_type: false
  tf_static:
    kind: tf
    topics: [/tf_static]
    types: [tf2_msgs/msg/TFMessage, tf/msg/tfMessage]
    required: false
    by_type: false
cameras:
  spherical:
    model: equirectangular      # column W/2 = forward; columns grow to the right: phi = (W/2 - u) * 2*pi / W
    width: 960
    height: 480
    frame_id: theta_link
    mount_height_m: 0.35
  fisheye:
    model: equidistant          # r = f * theta
    fov_deg: 170
    width: 640
    height: 480
    fx: 155.0
    fy: 155.0
    cx: 320.0
    cy: 240.0
    frame_id: fisheye_optical
# Used when a recording has no /tf_static. T_parent_child: child pose in parent; rpy in radians.
extrinsics:
  - {parent: base_link, child: theta_link, xyz: [0.0, 0.0, 0.35], rpy: [0.0, 0.0, 0.0]}
  - {parent: base_link, child: fisheye_link, xyz: [0.10, 0.0, 0.30], rpy: [0.0, 0.0, 0.0]}
  - {parent: fisheye_link, child: fisheye_optical, xyz: [0.0, 0.0, 0.0], rpy: [-1.5707963267948966, 0.0, -1.5707963267948966]}
  - {parent: base_link, child: laser, xyz: [0.0, 0.0, 0.20], rpy: [0.0, 0.0, 0.0]}
ar_detections:
  frame_id: fisheye_optical     # frame of AlvarMarkers poses unless the message header names one
