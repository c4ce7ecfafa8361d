<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_testing</name>
  <version>0.2.0</version>
  <description>Public test helpers: compiled kernels against their plain-Python form, broken bags, and launch_testing habits for pytest on the process supervisor.</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys are rosdep keys. ROS packages: their names. Python libraries: their rosdistro
       keys (rosdep/python.yaml) where one exists: python3-numpy, python3-scipy, python3-yaml,
       python3-matplotlib, python3-numba, python3-pytest.
       test/test_packaging.py checks the exec_depends against what the code imports (lazy
       imports count). -->
  <!-- No hsv_* package: every package's tests test_depend on this one, so it depends on none
       of them (a cycle colcon refuses). The launcher is given its supervisor
       (hsv_bringup.supervisor.Supervisor) by the test; rclpy: the probe node.
       python3-pytest is an exec_depend: the fixture is part of the helpers. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pytest</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
