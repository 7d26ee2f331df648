# LeRobot datasets of HuRoN: the hub copy lerobot/berkeley_gnm_sac_son (v2.1 or v3.0) and huron-data's own
# LeRobot export (huron-data export --format lerobot). Format: schemas/profile.schema.yaml.
#   huron-data convert PATH/berkeley_gnm_sac_son --profile lerobot_sac_son -o OUT
# LeRobot stores a timestamp per frame (frame index / fps); those are the episode's times, recorded as
# derived (times_derived_hz = fps). Features a dataset lacks are skipped.
name: lerobot_sac_son
description: >
  LeRobot copies of HuRoN: a camera video (observation.images.image, or .fisheye / .spherical in a
  huron-data export), observation.state [x, y, yaw, ...], action.
require_any: [odometry, fisheye, spherical]
# convert picks this profile by itself for these datasets (their own metadata: dataset_info.json's name for
# RLDS, the directory = the hub repository's name for LeRobot); --profile still overrides it
datasets: {format: lerobot, names: [berkeley_gnm_sac_son]}
steps:
  features:
    # video frames, decoded, become sensor_msgs/Image; convert stores them as JPEG (jpeg_quality)
    observation.images.image: {as: image, topic: /observation/images/fisheye}
    observation.images.fisheye: {as: image, topic: /observation/images/fisheye}
    observation.images.spherical: {as: image, topic: /observation/images/spherical}
    observation.state: {as: pose2d, topic: /observation/state, fields: [x, y, yaw]}
    action: {as: action}
    task: {as: task}                                        # the episode's task text (meta/tasks)
roles:
  fisheye:
    kind: camera
    topics: [/observation/images/fisheye]
    types: [sensor_msgs/msg/Image]
    by_type: false
  spherical:
    kind: camera
    topics: [/observation/images/spherical]
    types: [sensor_msgs/msg/Image]
    by_type: false
  odometry:
    kind: odometry
    topics: [/observation/state]
    types: [nav_msgs/msg/Odometry]
    by_type: false
  actions:
    kind: other
    topics: [/actions]
    types: [std_msgs/msg/Float64MultiArray]
    by_type: false
