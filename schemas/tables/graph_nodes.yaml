name: graph_nodes
description: "Topological graph of an episode (episodes/<id>/graph_nodes.parquet): camera frames subsampled by time (default 0.5 fps) as nodes."
fields:
  - {name: node, type: int32, description: node number (0-based, in time order)}
  - {name: step, type: int32, description: "index k of the time grid t_first + k / fps the node was taken at (gaps skip steps)"}
  - {name: camera, type: string, description: camera role of the node image}
  - {name: frame_index, type: int32, description: row of the node image in the frames table of the camera}
  - {name: t_ns, type: int64, unit: ns, description: log time of the node image}
  - {name: x, type: float64, nullable: true, unit: m, description: odometry x of the frame}
  - {name: y, type: float64, nullable: true, unit: m, description: odometry y of the frame}
  - {name: yaw, type: float64, nullable: true, unit: rad, description: odometry yaw of the frame}
