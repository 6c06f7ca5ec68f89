"""Thin rclpy nodes: convert messages, call the core, convert back, publish."""
