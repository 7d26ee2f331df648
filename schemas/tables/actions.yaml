name: actions
description: >
  The actions an episode dataset (RLDS, LeRobot) stores per step, kept as they are: one row per step and
  action feature (e.g. OXE berkeley_gnm_sac_son's action and action_angle). Velocities for training come
  from odometry (frames.v, frames.omega), not from here.
fields:
  - {name: t_ns, type: int64, unit: ns, description: time of the step (derived from the step index and the step rate)}
  - {name: name, type: string, description: the action feature (action, action_angle, ...)}
  - {name: values, type: "list<float64>", description: the feature's values at this step, in the source's order and units}
