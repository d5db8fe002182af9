rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    bcr_hop/control_rate_hz: '500'
    bcr_hop/parameters_yaml: "com_state_max_deviation_m: 0.15\ncom_state_timeout_s:
      0.1\ncontact_sensing: true\ncontrol_rate_hz: 500\ndiagnostics_rate_hz: 10.0\n\
      feet.half_separation: 0.0485\nfeet.length: 0.1\nfeet.width: 0.055\nfoot_pose_max_deviation_m:
      0.05\nfoot_pose_timeout_s: 0.1\ngoal_queue_size: 16\nhop.T: 0.5\nhop.T1: 0.2\n\
      hop.T2: 0.3\nhop.beta: 1.5\nhop.end_tolerance: 0.002\nhop.end_velocity_tolerance:
      0.05\nhop.fz_margin: 0.5\nhop.fz_window: 0.25\nhop.gravity: 9.8\nhop.landing_correction:
      true\nhop.lift_height: 0.01\nhop.liftoff_force: 0.0\nhop.max_com_height: 0.288\n\
      hop.max_com_offset: 0.089\nhop.max_flight_apex: 0.045\nhop.max_ground_change:
      0.05\nhop.max_hop_distance: 0.06\nhop.max_landing_duration: 0.4\nhop.max_takeoff_duration:
      0.4\nhop.max_yaw_change: 0.8\nhop.min_com_height: 0.2\nhop.q: [1.0, 2.0, 0.2,
      0.1]\nhop.reference_blend: 0.1\nhop.reference_blend_max_offset: 0.001\nhop.reference_blend_max_velocity:
      0.05\nhop.rkg_steps_per_phase: 100\nhop.timing: auto\nhop.touchdown_force: 30.0\n\
      hop.vertical_mode: default\nhop.z1: 0.25\nhop.z2: 0.255\nhop.zT: 0.25\nhop.zmp_margin:
      0.005\nhop.zmp_mode: constrained\nik.acceleration_limit: 5000.0\nik.active_set_passes:
      12\nik.angular_momentum: 10.0\nik.braking_fraction: 0.5\nik.com: 10.0\nik.com_tolerance:
      1.0e-06\nik.damping: 1.0e-06\nik.feet: 10.0\nik.limit_passes: 3\nik.max_iterations:
      4\nik.method: qp\nik.posture: 0.01\nik.soft_progress: 0.8\nik.soft_tolerance:
      1.0e-06\nik.sole_tolerance: 1.0e-06\nik.step_tolerance: 1.0e-05\nik.trunk_attitude:
      0.01\nik.upper_body_motion_cost: 0.0003\nik.velocity_limits: false\nlimit_output:
      true\nlookahead: true\nplan_ahead_s: 0.01\nrealtime_priority: 0\nrobot.characteristic_length:
      0.0\nrobot.left_sole_frame: l_sole\nrobot.left_sole_parent: ''\nrobot.locked_joints:
      ''\nrobot.reference_posture: ''\nrobot.right_sole_frame: r_sole\nrobot.right_sole_parent:
      ''\nrobot.sole_offset_xyz: [0.0, 0.0, 0.0]\nrobot.trunk_frame: torso\nstart.com_height:
      0.26\nstart.x: 0.0\nstart.y: 0.0\nstart.yaw: 0.0\ntiming_log_path: ''\nurdf_path:
      ''\nworld_frame: world\n"
    bcr_hop/recorded_by: bcr-hop demo
  duration:
    nanoseconds: 1300000000
  files:
  - duration:
      nanoseconds: 1300000000
    message_count: 4086
    path: bag.mcap
    starting_time:
      nanoseconds_since_epoch: 1000000000
  message_count: 4086
  relative_file_paths:
  - bag.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 131
    topic_metadata:
      name: /clock
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 1
    topic_metadata:
      name: /hop_goals
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/PoseArray
      type_description_hash: 
        RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0
  - message_count: 1
    topic_metadata:
      name: /hop_goal
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 32
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 131
    topic_metadata:
      name: /com_state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: best_effort
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 651
    topic_metadata:
      name: /joint_states
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 651
    topic_metadata:
      name: /com_reference
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 552
    topic_metadata:
      name: /zmp_reference
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 651
    topic_metadata:
      name: /base_pose
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 651
    topic_metadata:
      name: /zmp_markers
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: visualization_msgs/msg/MarkerArray
      type_description_hash: 
        RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
  - message_count: 13
    topic_metadata:
      name: /diagnostics
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  - message_count: 651
    topic_metadata:
      name: /tf
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 100
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  - message_count: 1
    topic_metadata:
      name: /tf_static
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  - message_count: 1
    topic_metadata:
      name: /robot_description
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  version: 9
