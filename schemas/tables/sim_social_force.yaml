name: sim_social_force
description: >
  Social force simulation of one robot (agent 0) and one pedestrian (agent 1) per
  scenario, as in the SACSoN appendix "Simulation dataset from social force model".
  Long form, one row per (scenario, step, agent), sorted by scenario, step, agent.
  Positions in the simulation's world frame (metres, circles centred at the origin).
  Written by huron_data.sim.simulate.write_simulation as social_force.parquet next to
  a social_force.json sidecar holding every parameter.
fields:
  - {name: scenario, type: int32, unit: "", description: "scenario index, 0..n_scenarios-1"}
  - {name: step, type: int16, unit: "", description: "time step, 0 = initial state"}
  - {name: t_s, type: float64, unit: s, description: "time since the start of the scenario, step * dt"}
  - {name: agent, type: int8, unit: "", description: "0 = robot, 1 = pedestrian"}
  - {name: x, type: float64, unit: m, description: "position x"}
  - {name: y, type: float64, unit: m, description: "position y"}
  - {name: vx, type: float64, unit: m/s, description: "velocity x after the step (semi-implicit Euler)"}
  - {name: vy, type: float64, unit: m/s, description: "velocity y after the step"}
  - {name: goal_x, type: float64, unit: m, description: "the agent's goal x (the robot's goal is the shortened one)"}
  - {name: goal_y, type: float64, unit: m, description: "the agent's goal y"}
