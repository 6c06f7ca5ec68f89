"""ROS-free numerical core. Nothing below this package may import rclpy or any *_msgs package."""
