<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_bringup</name>
  <version>0.1.0</version>
  <description>Scenarios, the offline closed-loop runner, the recorder and run orchestration, metrics and bag tools.</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hsv_msgs_py</exec_depend>
  <exec_depend>hsv_plant</exec_depend>
  <exec_depend>hsv_reference</exec_depend>
  <exec_depend>hsv_eso</exec_depend>
  <exec_depend>hsv_controller</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
