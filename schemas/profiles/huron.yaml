# Topic roles of the HuRoN robot (SACSoN). Format: schemas/profile.schema.yaml.
name: huron
description: >
  HuRoN: RICOH THETA S spherical camera (raw dual fisheye), 170 degree fisheye, 2D LiDAR, wheel odometry,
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
  spherical_info:
    kind: camera_info           # intrinsics of the camera <role>_info names; bound by name only
    topics: [/theta/camera_info, /spherical/camera_info, /camera/spherical/camera_info]
    types: [sensor_msgs/msg/CameraInfo]
    required: false
    by_type: false
  fisheye_info:
    kind: camera_info
    topics: [/fisheye_image/camera_info, /fisheye/camera_info, /camera/fisheye/camera_info]
    types: [sensor_msgs/msg/CameraInfo]
    required: false
    by_type: false
  scan:
    kind: scan
    topics: [/scan, /base_scan, /laser/scan]
    types: [sensor_msgs/msg/LaserScan]
    required: false
    by_type: true
  odometry:
    kind: odometry
    # nav_msgs/Odometry first; poses (ground truth, motion capture, a localiser) by name only, since a
    # PoseStamped is as often a goal; TF with --topic odometry=/tf (frames: odometry.tf_frames below)
    topics: [/odometry, /odom, /wheel_odom, /encoder, /ground_truth/pose, /ground_truth, /pose, /robot_pose,
             /amcl_pose, /mocap/pose]
    types: [nav_msgs/msg/Odometry, geometry_msgs/msg/PoseStamped, geometry_msgs/msg/PoseWithCovarianceStamped,
            tf2_msgs/msg/TFMessage, tf/msg/tfMessage]
    required: false
    by_type: [nav_msgs/msg/Odometry]
  bumper:
    kind: bumper
    topics: [/bumper]
    types: [ca_msgs/msg/Bumper, create_msgs/msg/Bumper]
    required: false
    by_type: true
  ar_detections:
    kind: ar_detections
    topics: [/ar_pose_marker, /fiducial_transforms, /tag_detections, /apriltag/detections, /detections]
    types: [ar_track_alvar_msgs/msg/AlvarMarkers, fiducial_msgs/msg/FiducialTransformArray,
            apriltag_ros/msg/AprilTagDetectionArray, apriltag_msgs/msg/AprilTagDetectionArray]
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
    # RICOH THETA S streaming its raw dual-fisheye image (the authors' released sample, NHirose/SACSoN):
    # front lens (along +x of theta_link) in the left half, back lens (along -x) in the right half,
    # image up = +z. Lens centres and radii are fractions of the image, so this serves 1280x640,
    # 1920x960 and the 256x128 training copy alike (docs/CAMERAS.md derives every number).
    model: dual_fisheye
    width: 1280                 # replaced by the recorded images' size at convert time
    height: 640
    frame_id: theta_link
    mount_height_m: 0.35        # the authors' README: camera at 0.35 m; consistent with the sample (docs/CAMERAS.md)
    lenses:
      - {name: front, cx: 0.25, cy: 0.5, rx: 0.25, ry: 0.5, fov_deg: 190.0, projection: equidistant, yaw_deg: 0.0}
      - {name: back, cx: 0.75, cy: 0.5, rx: 0.25, ry: 0.5, fov_deg: 190.0, projection: equidistant, yaw_deg: 180.0}
    occlusions:
      # the robot's body at the bottom of the back lens, traced from the released mask (utils/mask_360view.csv):
      # IoU of the resulting mask with the released one 0.997 at 256x128
      - lens: back
        what: robot body
        polygon: [[0.6016, 1.0312], [0.6016, 0.7656], [0.6172, 0.75], [0.6484, 0.7344], [0.6797, 0.7109],
                  [0.7109, 0.6875], [0.7891, 0.6875], [0.8203, 0.7109], [0.8516, 0.7344], [0.8828, 0.7539],
                  [0.8984, 0.7617], [0.8984, 1.0312]]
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
  frame_id: fisheye_optical
# odometry from TF (--topic odometry=/tf): the transforms parent -> child
odometry:
  tf_frames: [odom, base_link]     # frame of AlvarMarkers poses unless the message header names one
