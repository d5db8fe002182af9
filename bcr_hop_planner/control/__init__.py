"""Control: the hop controller, one tick = ``step(t)`` (pure; no ROS)."""
