<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hsv_studies</name>
  <version>0.2.0</version>
  <description>Studies over runs: compare, the paper reproduction, dispersion campaigns with paired statistics, the worst-case search and Dask execution.</description>
  <maintainer email="gnc@example.com">HSV GNC team</maintainer>
  <license>Apache-2.0</license>

  <!-- Keys are rosdep keys. ROS packages: their names. Python libraries: their rosdistro
       keys (rosdep/python.yaml) where one exists: python3-numpy, python3-scipy, python3-yaml,
       python3-matplotlib, python3-numba, python3-pytest.
       python3-numba: rosdistro maps it for Debian and Ubuntu bionic/focal only; on noble
       (Jazzy) it comes from pip (requirements.lock).
       Without a rosdistro key, named by its convention for pip-installed keys
       (python3-<PyPI name>-pip; they resolve through a local rosdep source, the versions
       are pinned in requirements.lock): python3-distributed-pip.
       test/test_packaging.py checks the exec_depends against what the code imports (lazy
       imports count). -->
  <!-- python3-distributed-pip: Dask execution of campaigns (campaign_exec.py and
       dask_plan.py, import distributed; PyPI dask[distributed], which brings dask). -->
  <exec_depend>hsv_msgs_py</exec_depend>
  <exec_depend>hsv_controller</exec_depend>
  <exec_depend>hsv_bag</exec_depend>
  <exec_depend>hsv_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>hsv_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
