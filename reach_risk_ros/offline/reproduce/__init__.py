"""The paper's section-5 experiments on simulated data (``reach-risk reproduce``), ROS-free."""
