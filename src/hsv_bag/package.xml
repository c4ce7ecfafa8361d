<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_bag</name>
  <version>0.2.0</version>
  <description>Run bags as rosbag2 writes them (MCAP with CRCs, metadata version 9), recovery and inspect.</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys are rosdep keys. ROS packages: their names. Python libraries: their rosdistro
       keys (rosdep/python.yaml) where one exists: python3-numpy, python3-scipy, python3-yaml,
       python3-matplotlib, python3-numba, python3-pytest.
       Without a rosdistro key, named by its convention for pip-installed keys
       (python3-<PyPI name>-pip; they resolve through a local rosdep source, the versions
       are pinned in requirements.lock): python3-backports-zstd-pip, python3-mcap-pip, python3-rosbags-pip.
       test/test_packaging.py checks the exec_depends against what the code imports (lazy
       imports count). -->
  <!-- python3-backports-zstd-pip: zstd MCAP chunks (Python >= 3.14: compression.zstd).
       std_msgs, sensor_msgs, trajectory_msgs, rosgraph_msgs: named by type in inspect.py,
       which prints the bag's messages (decoded with the contract's codecs). -->
  <exec_depend>hsv_msgs_py</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-backports-zstd-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>hsv_testing</test_depend>
  <test_depend>python3-mcap-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
