"""Planning: the enhanced-BCR hop planner (pure numpy + osqp; no ROS, no pinocchio)."""
