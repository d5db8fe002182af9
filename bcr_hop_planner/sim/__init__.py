"""Physics check of the planner in MuJoCo (optional ``sim`` extra; never imports ROS).

- :mod:`bcr_hop_planner.sim.mujoco_model`: the shipped URDF compiled by MuJoCo with a free
  joint, sole boxes with friction, a floor and PD actuators; state maps to and from pinocchio.
- :mod:`bcr_hop_planner.sim.closed_loop`: planner -> IK -> MuJoCo, each hop replanned from the
  measured COM state.
- :mod:`bcr_hop_planner.sim.monitor`: per-hop metrics measured in the simulator (flight time,
  landing error, tilt, contacts, ZMP), the acceptance thresholds and the per-hop table.
- :mod:`bcr_hop_planner.sim.render`: offscreen frames and an animated GIF.
- :mod:`bcr_hop_planner.ros.sim_driver`: the same loop with the ROS node in the middle (the only
  module here that imports rclpy).
"""
