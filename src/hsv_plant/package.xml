<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_plant</name>
  <version>0.2.0</version>
  <description>Winged-cone hypersonic vehicle pitch-plane plant: kernels of eq. (1)-(2), US76 table, RK4 simulator and the plant node (owns /clock).</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys are rosdep keys. ROS packages: their names. Python libraries: their rosdistro
       keys (rosdep/python.yaml) where one exists: python3-numpy, python3-scipy, python3-yaml,
       python3-matplotlib, python3-numba, python3-pytest.
       Without a rosdistro key, named by its convention for pip-installed keys
       (python3-<PyPI name>-pip; they resolve through a local rosdep source, the versions
       are pinned in requirements.lock): python3-ambiance-pip.
       test/test_packaging.py checks the exec_depends against what the code imports (lazy
       imports count). -->
  <!-- python3-ambiance-pip: atmosphere.build_table only (the US76 table is shipped in data/;
       nodes do not import ambiance). Trim, linearisation and the design schedule are in
       hsv_design, which imports this package (never the reverse).
       rclpy comes through hsv_msgs_py.rosnode (not imported here). -->
  <exec_depend>hsv_msgs_py</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-ambiance-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>hsv_testing</test_depend>
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
