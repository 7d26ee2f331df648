name: graph_edges
description: "Edges of an episode's topological graph (episodes/<id>/graph_edges.parquet): consecutive nodes, with their temporal distance."
fields:
  - {name: source, type: int32, description: node number}
  - {name: target, type: int32, description: next node number}
  - {name: dt_s, type: float64, unit: s, description: time between the two node images}
  - {name: steps, type: int32, description: node steps of the time grid between them (1 without gaps)}
  - {name: distance_m, type: float64, nullable: true, unit: m, description: odometry path length between the two nodes (null without poses)}
