<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fpca_interfaces</name>
  <version>0.2.0</version>
  <description>Interfaces of the fpca humanlike motion service: the PlanMotion service (a plan as a
    trajectory_msgs/JointTrajectory), answered by the node /fpca over rmw_zenoh.</description>
  <maintainer email="fpca@example.org">fpca maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
