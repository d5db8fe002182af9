# PAL Robotics Talos (example-robot-data's talos_reduced.urdf) for planner_node: only what
# differs from config/planner.yaml. Load both, this one last:
#   ros2 run bcr_hop_planner planner_node --ros-args \
#     --params-file config/planner.yaml --params-file config/talos.yaml -p urdf_path:=<talos_reduced.urdf>
# Heights are the shipped robot's scaled by the standing COM height (0.87 m / 0.26 m); the sole
# size is the URDF's sole collision box.
/**:
  ros__parameters:
    robot:
      left_sole_frame: 'left_sole_link'
      right_sole_frame: 'right_sole_link'
      trunk_frame: 'torso_2_link'
      characteristic_length: 1.75  # [m] Talos' height (its URDF's meshes are not loaded)
    start:
      com_height: 0.87
    feet:
      length: 0.2
      width: 0.1
      half_separation: 0.085
    hop:
      z1: 0.9
      z2: 0.92
      zT: 0.9
      max_hop_distance: 0.4
      lift_height: 0.04
