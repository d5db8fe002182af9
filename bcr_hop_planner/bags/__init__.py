"""Bags: rosbag2 (MCAP) read/write/compare and bag analysis with ``rosbags`` only (no rclpy)."""
