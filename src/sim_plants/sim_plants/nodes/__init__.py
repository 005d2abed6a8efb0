"""Thin rclpy nodes over the plant models (plant_node) and their ROS-free helpers (validation)."""
