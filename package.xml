<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>reach_risk_ros</name>
  <version>0.1.0</version>
  <description>
    Online collision-risk monitoring for highway driving: a cached backward reachable set proves
    interactions safe, a prediction-based confidence-aware stochastic forward reachable set
    estimates the collision probability of the rest (Wang et al., reachability-based
    confidence-aware probabilistic collision detection in highway driving).
  </description>
  <maintainer email="maintainers@reach-risk.invalid">reach_risk_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>reach_risk_msgs</depend>
  <depend>std_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- torch, rosbags and mcap have no rosdep keys everywhere; they come from requirements.txt -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
