# Unitree G1 (example-robot-data's g1_29dof_rev_1_0.urdf) for planner_node: only what differs
# from config/planner.yaml. Load both, this one last (docs/robots.md):
#   ros2 run bcr_hop_planner planner_node --ros-args --params-file config/planner.yaml \
#     --params-file config/g1.yaml -p urdf_path:=<g1_29dof_rev_1_0.urdf>
# or simulate it: bcr-hop sim --params-file config/g1.yaml (urdf_path below is resolved
# inside the installed example-robot-data wheel when it is relative).
# Values 0 are derived from the URDF at start-up (docs/robots.md): the standing COM height at
# the posture below, the sole size from the four collision spheres under each ankle roll link
# (0.17 x 0.06 m), the feet separation, the hop heights (the shipped robot's scaled by the
# standing COM height / 0.26 m) and the auto-timing bounds (robot/hop_bounds.py).
/**:
  ros__parameters:
    # the measured-flight landing of contact_sensing is tuned on the shipped robot; with it
    # a hop of G1's demo is refused as out of reach (bcr-hop sim, 2026-12-21): G1 lands on the
    # plan timing
    contact_sensing: false
    urdf_path: 'example-robot-data/robots/g1_description/urdf/g1_29dof_rev_1_0.urdf'
    robot:
      # the URDF has no sole frames: add them on the ankle roll links, at the centre of the
      # collision spheres (x -0.05 ... 0.12 m) and on their bottom (z -0.03 - 0.005 m)
      left_sole_frame: 'l_sole'
      right_sole_frame: 'r_sole'
      left_sole_parent: 'left_ankle_roll_link'
      right_sole_parent: 'right_ankle_roll_link'
      sole_offset_xyz: [0.035, 0.0, -0.035]
      trunk_frame: 'pelvis'
      characteristic_length: 1.32  # [m] G1's height (its collision geometry is meshes)
      # knees bent 1.4 rad: the standing COM 0.58 m, the legs 0.1 m from full extension
      reference_posture: 'left_hip_pitch_joint: -0.7, left_knee_joint: 1.4,
        left_ankle_pitch_joint: -0.7, right_hip_pitch_joint: -0.7, right_knee_joint: 1.4,
        right_ankle_pitch_joint: -0.7'
      # waist and arms held (17 joints): the 12 leg joints hop. The arms may be freed with
      # ik.upper_body_motion_cost 1e-2 (their angles then go into reference_posture); the
      # waist may not: its 35 N m pitch motor cannot carry the 17 kg upper body (docs/robots.md).
      locked_joints: 'waist_yaw_joint: 0.0, waist_roll_joint: 0.0, waist_pitch_joint: 0.0,
        left_shoulder_pitch_joint: 0.0, left_shoulder_roll_joint: 0.2,
        left_shoulder_yaw_joint: 0.0, left_elbow_joint: 0.6, left_wrist_roll_joint: 0.0,
        left_wrist_pitch_joint: 0.0, left_wrist_yaw_joint: 0.0,
        right_shoulder_pitch_joint: 0.0, right_shoulder_roll_joint: -0.2,
        right_shoulder_yaw_joint: 0.0, right_elbow_joint: 0.6, right_wrist_roll_joint: 0.0,
        right_wrist_pitch_joint: 0.0, right_wrist_yaw_joint: 0.0'
    start:
      com_height: 0.0
    feet:
      length: 0.0
      width: 0.0
      half_separation: 0.0
    hop:
      z1: 0.0
      z2: 0.0
      zT: 0.0
      max_takeoff_duration: 0.0
      max_landing_duration: 0.0
      max_flight_apex: 0.0
      min_com_height: 0.0
      max_com_height: 0.0
      max_com_offset: 0.0
      max_hop_distance: 0.2
      lift_height: 0.04
      # the shipped robot's 30 m/s^2 force step at touchdown (config/planner.yaml) lands G1's
      # turn 9.5 mm off with 2 bounces; without it 4.6 mm and none (bcr-hop sim, 2026-12-21)
      touchdown_force: 0.0
    ik:
      # the middle of the window that passes every bcr-hop sim run of docs/robots.md: 0.03-0.07
      # (0.01: the in-place hop lands 15-20 mm off; 0.1: --contact and --sequence-scale 2 fail)
      trunk_attitude: 0.05
