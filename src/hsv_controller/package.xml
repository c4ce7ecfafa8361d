<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_controller</name>
  <version>0.2.0</version>
  <description>Adaptive backstepping (eqs. 21-26) and ADRC (eq. 36) pitch laws (kernels), gain tables and the controller node.</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys are rosdep keys. ROS packages: their names. Python libraries: their rosdistro
       keys (rosdep/python.yaml) where one exists: python3-numpy, python3-scipy, python3-yaml,
       python3-matplotlib, python3-numba, python3-pytest.
       test/test_packaging.py checks the exec_depends against what the code imports (lazy
       imports count). -->
  <!-- The laws import only the contract package (the ESO's estimate comes on the wire); the
       GA re-tuning of the ADRC gains is design work (hsv_design, hsv-tune-adrc).
       rclpy comes through hsv_msgs_py.rosnode (not imported here). -->
  <exec_depend>hsv_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>hsv_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
