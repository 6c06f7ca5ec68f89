"""The online core: what the nodes run in the vehicle, ROS-free.

Types (:mod:`.types`), the BRS value table and its lookup (:mod:`.brs`), predictor inference
(:mod:`.predict`), the SFRS and the risk monitor (:mod:`.sfrs`), package resources
(:mod:`.resources`). Nothing below this package imports rclpy, a *_msgs package, matplotlib,
tqdm or :mod:`reach_risk_ros.offline` (``test/core/test_ros_free.py``,
``test/core/test_layers.py``). Offline tools are :mod:`reach_risk_ros.offline`.
"""
