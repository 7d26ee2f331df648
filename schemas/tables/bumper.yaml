name: bumper
description: Bumper and cliff-light sensors (ca_msgs/Bumper) at their native rate.
fields:
  - {name: t_ns, type: int64, unit: ns, description: log time}
  - {name: stamp_ns, type: int64, unit: ns, description: header stamp}
  - {name: left, type: bool, description: is_left_pressed}
  - {name: right, type: bool, description: is_right_pressed}
  - {name: light_left, type: bool, description: is_light_left}
  - {name: light_front_left, type: bool, description: is_light_front_left}
  - {name: light_center_left, type: bool, description: is_light_center_left}
  - {name: light_center_right, type: bool, description: is_light_center_right}
  - {name: light_front_right, type: bool, description: is_light_front_right}
  - {name: light_right, type: bool, description: is_light_right}
  - {name: signal_left, type: uint16, description: light_signal_left}
  - {name: signal_front_left, type: uint16, description: light_signal_front_left}
  - {name: signal_center_left, type: uint16, description: light_signal_center_left}
  - {name: signal_center_right, type: uint16, description: light_signal_center_right}
  - {name: signal_front_right, type: uint16, description: light_signal_front_right}
  - {name: signal_right, type: uint16, description: light_signal_right}
