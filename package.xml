<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rpr_singularity_control</name>
  <version>0.1.0</version>
  <description>
    Switching inverse-dynamics controller that drives a 2-RPR planar parallel
    manipulator through a drive (Type-II) singularity, after Özdemir (2008):
    plant node, controller node, recorder and an offline engine. Python packages:
    rpr_interfaces (the wire contract and node kit), rpr_plant, rpr_control, rpr_analysis.
  </description>
  <maintainer email="maintainers@example.org">rpr_singularity_control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
