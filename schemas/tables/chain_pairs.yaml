name: chain_pairs
description: "Materialized chained pairs (derived/chain_pairs.parquet): current frame n_c - n_cr on s_c, subgoal frame n_g + n_gr on s_g, T_gt = T_oc . T_mc . T_mg^-1 . T_og (planar), the subgoal pose in the current robot frame."
fields:
  - {name: pair_id, type: int32, description: row number (the chain id of `huron-data plot --chain`)}
  - {name: match_id, type: int32, description: chain_matches.match_id}
  - {name: tag_id, type: uint32, description: AR marker id}
  - {name: current_episode_id, type: string, description: episode s_c}
  - {name: current_frame, type: int32, description: "frame index n_c - n_cr (frames table of the camera)"}
  - {name: current_t_ns, type: int64, unit: ns, description: log time of the current frame}
  - {name: goal_episode_id, type: string, description: episode s_g}
  - {name: goal_frame, type: int32, description: frame index n_g + n_gr}
  - {name: goal_t_ns, type: int64, unit: ns, description: log time of the subgoal frame}
  - {name: n_cr, type: int32, description: offset on s_c in steps of 1/rate s}
  - {name: n_gr, type: int32, description: offset on s_g in steps of 1/rate s}
  - {name: x, type: float64, unit: m, description: T_gt translation x (subgoal ahead when > 0)}
  - {name: y, type: float64, unit: m, description: T_gt translation y}
  - {name: yaw, type: float64, unit: rad, description: T_gt yaw}
  - {name: T_gt, type: "fixed_size_list<float64>[16]", description: T_gt as a 4x4 row-major planar transform (REP-103 base frame)}
