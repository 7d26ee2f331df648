# The Open X-Embodiment (RLDS) copy of HuRoN: berkeley_gnm_sac_son. Format: schemas/profile.schema.yaml.
#   huron-data convert PATH/berkeley_gnm_sac_son/0.1.0 --profile oxe_sac_son -o OUT
# Its steps carry no time stamps: times are derived from the step index at steps.rate_hz (recorded in each
# episode as times_derived_hz). Velocities v, omega come from the poses, as for HuRoN bags.
name: oxe_sac_son
description: >
  OXE berkeley_gnm_sac_son (RLDS / TFDS): per step a 120x160 JPEG observation/image, observation/state
  [x, y, yaw] in the odometry frame, action (2) and action_angle (3), language_instruction.
require_any: [odometry, fisheye]
# convert picks this profile by itself for these datasets (their own metadata: dataset_info.json's name for
# RLDS, the directory = the hub repository's name for LeRobot); --profile still overrides it
datasets: {format: rlds, names: [berkeley_gnm_sac_son]}
steps:
  # the control frequency the OXE dataset sheet gives for berkeley_gnm_sac_son (as the Octo / OpenVLA
  # data configs use it); change it here if your copy was made at another rate
  rate_hz: 10
  features:
    observation/image: {as: image}                          # -> /observation/image (CompressedImage)
    observation/state: {as: pose2d, fields: [x, y, yaw]}    # -> /observation/state (Odometry)
    action: {as: action}                                    # -> /actions, table actions
    action_angle: {as: action}
    language_instruction: {as: task}                        # -> the episode's label task
roles:
  fisheye:
    kind: camera
    topics: [/observation/image]
    types: [sensor_msgs/msg/CompressedImage]
    by_type: false
    description: the robot's forward camera as GNM training uses it (resized to 160x120; no calibration shipped)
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
