<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_design</name>
  <version>0.2.0</version>
  <description>Design-time work on the vehicle, the reference and the laws together: trim, linearisation a1..a7, the nominal trajectory and the b0 = a4 design schedule, the initial state of a run, ADRC gain tuning; hsv-trim and hsv-tune-adrc.</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys are rosdep keys. ROS packages: their names. Python libraries: their rosdistro
       keys (rosdep/python.yaml) where one exists: python3-numpy, python3-scipy, python3-yaml,
       python3-matplotlib, python3-numba, python3-pytest.
       test/test_packaging.py checks the exec_depends against what the code imports (lazy
       imports count). -->
  <!-- The design composes the math packages (the plant model, the reference, the observer and
       the laws); none of them imports it. python3-scipy: the tuner (expm, differential
       evolution). No node here: nothing imports rclpy. Tests: python3-ambiance-pip checks the
       nominal trajectory against an independent integration on ambiance's atmosphere. -->
  <exec_depend>hsv_msgs_py</exec_depend>
  <exec_depend>hsv_plant</exec_depend>
  <exec_depend>hsv_reference</exec_depend>
  <exec_depend>hsv_eso</exec_depend>
  <exec_depend>hsv_controller</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>hsv_testing</test_depend>
  <test_depend>python3-ambiance-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
