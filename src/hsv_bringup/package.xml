<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_bringup</name>
  <version>0.2.0</version>
  <description>Running a scenario: scenarios, the compiled closed loop and batch engine, the offline runner, the node graph (supervisor, loopback DDS environment, recorder, live view), its results and the replay of its bags.</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys are rosdep keys. ROS packages: their names. Python libraries: their rosdistro
       keys (rosdep/python.yaml) where one exists: python3-numpy, python3-scipy, python3-yaml,
       python3-matplotlib, python3-numba, python3-pytest.
       python3-numba: rosdistro maps it for Debian and Ubuntu bionic/focal only; on noble
       (Jazzy) it comes from pip (requirements.lock).
       Without a rosdistro key, named by its convention for pip-installed keys
       (python3-<PyPI name>-pip; they resolve through a local rosdep source, the versions
       are pinned in requirements.lock): python3-foxglove-sdk-pip.
       test/test_packaging.py checks the exec_depends against what the code imports (lazy
       imports count). -->
  <!-- python3-foxglove-sdk-pip: the live view (liveview.py, import foxglove).
       rclpy: the replay (replay.py); the nodes reach it through hsv_msgs_py.rosnode.
       std_srvs: the replay's pause, resume and step services (replay_controls.py). The
       packages of the replayed messages come with hsv_msgs_py (topics.message_class). -->
  <exec_depend>hsv_msgs_py</exec_depend>
  <exec_depend>hsv_plant</exec_depend>
  <exec_depend>hsv_reference</exec_depend>
  <exec_depend>hsv_eso</exec_depend>
  <exec_depend>hsv_controller</exec_depend>
  <exec_depend>hsv_design</exec_depend>
  <exec_depend>hsv_bag</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>hsv_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
