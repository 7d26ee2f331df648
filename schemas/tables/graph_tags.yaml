name: graph_tags
description: "AR association list of an episode's topological graph (episodes/<id>/graph_tags.parquet), the paper's {n_ar, p_ar, n_node}: per pass of each tag, the node closest in time to its anchor and the tag pose in that node's robot frame."
fields:
  - {name: tag_id, type: uint32, description: AR marker id (n_ar)}
  - {name: node, type: int32, description: node number closest in time to the anchor detection (n_node)}
  - {name: pass_index, type: int32, description: pass of the tag within the episode}
  - {name: t_ns, type: int64, unit: ns, description: log time of the anchor detection}
  - {name: node_dt_s, type: float64, unit: s, description: node time minus detection time}
  - {name: px, type: float64, unit: m, description: tag position x in the node's base_link (p_ar)}
  - {name: py, type: float64, unit: m, description: tag position y}
  - {name: pz, type: float64, unit: m, description: tag position z}
  - {name: yaw, type: float64, unit: rad, description: yaw of the tag normal (its z axis) in the node's base_link}
  - {name: T_base_tag, type: "fixed_size_list<float64>[16]", description: tag pose in the node's base_link, 4x4 row-major}
