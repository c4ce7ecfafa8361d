<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_reference</name>
  <version>0.2.0</version>
  <description>Reentry pitch reference profiles with analytic derivatives (kernel) and the reference node.</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys are rosdep keys. ROS packages: their names. Python libraries: their rosdistro
       keys (rosdep/python.yaml) where one exists: python3-numpy, python3-scipy, python3-yaml,
       python3-matplotlib, python3-numba, python3-pytest.
       test/test_packaging.py checks the exec_depends against what the code imports (lazy
       imports count). -->
  <!-- rclpy comes through hsv_msgs_py.rosnode (not imported here). -->
  <exec_depend>hsv_msgs_py</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>hsv_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
