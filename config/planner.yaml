# Parameters of planner_node, every one with its unit. Load with:
#   ros2 run bcr_hop_planner planner_node --ros-args --params-file config/planner.yaml
# '/**' matches the node whatever its name or namespace. Write doubles with a decimal point.
/**:
  ros__parameters:
    control_rate_hz: 500  # [Hz] control tick rate; every output topic is published at this rate (tick k at t0 + k * 1e9 // rate ns)
    world_frame: 'world'  # [-] frame of com_state, hop_goal(s) and of every output
    com_state_timeout_s: 0.1  # [s] age after which the COM estimate is stale and hops are planned from the reference state
    goal_queue_size: 16  # [-] maximum queued goals; the newest is rejected when full
    urdf_path: ''  # [-] URDF of the robot; empty = the shipped robot (a robot_description message replaces it)
    diagnostics_rate_hz: 10.0  # [Hz] rate of /diagnostics (every round(control_rate_hz / diagnostics_rate_hz) ticks)
    timing_log_path: ''  # [-] benchmarks: write every tick's timing (k, lateness, compute time) as CSV to this file at shutdown; empty = off
    start:
      x: 0.0  # [m] initial feet midpoint x in the world frame
      y: 0.0  # [m] initial feet midpoint y in the world frame
      yaw: 0.0  # [rad] initial feet yaw
      com_height: 0.26  # [m] initial standing COM height above the ground
    hop:
      T1: 0.2  # [s] Lift-off time, > 0
      T2: 0.3  # [s] Landing time, > T1
      T: 0.5  # [s] End of the hop (end of the landing support phase), > T2
      z1: 0.27  # [m] COM height above the take-off ground at lift-off
      z2: 0.28  # [m] COM height above the landing ground at landing
      zT: 0.27  # [m] COM height above the landing ground at the end of the hop
      beta: 1.5  # [-] ZMP convergence rate of eq. 13 relative to omega, > 0 and != 1
      q: [1.0, 2.0, 0.2, 0.1]  # [-] Diagonal of the relaxation weight Q of eq. 19 (xZ0, xZT, xT, vT/wT), all > 0
      lift_height: 0.02  # [m] Foot lift height hK during flight, above the higher ground, >= 0
      gravity: 9.8  # [m/s^2] Gravity acceleration g, > 0
      zmp_margin: 0.005  # [m] Distance the planned ZMP keeps inside the support polygon, >= 0
      fz_margin: 0.5  # [m/s^2] Minimum of z'' + g away from lift-off and landing in the default vertical profile, >= 0
      vertical_mode: 'default'  # [-] 'default' (never pulls on the ground) or 'paper' (the quartic) (default | paper)
      zmp_mode: 'constrained'  # [-] 'constrained' (QP with the ZMP inside the support polygon, OSQP) or 'closed_form' (eq. 20 as printed) (constrained | closed_form)
      landing_correction: true  # [-] Iterate the plan so that the re-integrated COM ends on the goal
      rkg_steps_per_phase: 100  # [-] Runge-Kutta-Gill steps in each support phase (eq. 4 re-integration)
      fz_window: 0.25  # [-] Fraction of each support phase, next to lift-off/landing, over which the default profile's bound on z'' + g ramps linearly from 0 to fz_margin, in (0, 1)
      max_hop_distance: 0.15  # [m] Largest horizontal distance between the take-off and landing feet midpoints, > 0
      max_yaw_change: 0.8  # [rad] Largest change of foot yaw in one hop, > 0
      max_ground_change: 0.05  # [m] Largest height difference between take-off and landing ground, >= 0
    feet:
      length: 0.1  # [m] Sole length along the foot's x axis, > 0
      width: 0.055  # [m] Sole width along the foot's y axis, > 0
      half_separation: 0.0485  # [m] Lateral distance from the feet's midpoint to each sole centre
