"""Robot: model loading, weighted IK, limits and whole-body checks (pure pinocchio; no ROS)."""
