"""The only layer that touches ROS messages: conversions, parameters, QoS profiles."""
