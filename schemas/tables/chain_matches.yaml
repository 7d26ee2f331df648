name: chain_matches
description: "Ordered anchor matches (derived/chain_matches.parquet): two passes of the same tag (same environment), current side s_c and goal side s_g. (x, y, yaw) is T_c_g = T_mc . T_mg^-1 reduced to the plane: the goal anchor frame in the current anchor frame."
fields:
  - {name: match_id, type: int32, description: row number; chain_pairs and ChainIndex refer to it}
  - {name: tag_id, type: uint32, description: AR marker id}
  - {name: environment, type: string, description: environment label of both episodes (empty when unlabelled)}
  - {name: current_anchor_id, type: int32, description: anchor on s_c (chain_anchors.anchor_id)}
  - {name: goal_anchor_id, type: int32, description: anchor on s_g}
  - {name: current_episode_id, type: string, description: episode s_c}
  - {name: goal_episode_id, type: string, description: episode s_g}
  - {name: current_frame, type: int32, description: anchor frame n_c on s_c}
  - {name: goal_frame, type: int32, description: anchor frame n_g on s_g}
  - {name: x, type: float64, unit: m, description: T_c_g translation x}
  - {name: y, type: float64, unit: m, description: T_c_g translation y}
  - {name: yaw, type: float64, unit: rad, description: T_c_g yaw}
  - {name: tilt_deg, type: float64, unit: deg, description: "residual: angle between the z axis of T_c_g (SE(3)) and the vertical"}
  - {name: dz_m, type: float64, unit: m, description: "residual: z offset of T_c_g"}
  - {name: same_episode, type: bool, description: both passes are laps of one episode (only with --laps)}
  - {name: n_valid_pairs, type: int32, description: "offset pairs (n_cr, n_gr) in [0, N_m]^2 with both frames present and the subgoal ahead"}
