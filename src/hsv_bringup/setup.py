from setuptools import setup

package_name = 'hsv_bringup'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: ['scenarios/*.yaml', 'foxglove/*.json', 'config/*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/foxglove', ['hsv_bringup/foxglove/hsv_layout.json']),
        ('share/' + package_name + '/config', ['hsv_bringup/config/fastdds_localhost.xml']),
        # the colcon environment hook (registered in colcon.pkg): the loopback DDS environment
        ('share/' + package_name + '/hook', ['hook/ros_env.sh']),
    ],
    install_requires=[
        'setuptools', 'numpy', 'numba', 'pyyaml', 'matplotlib', 'hsv_msgs_py', 'hsv_plant',
        'hsv_reference', 'hsv_eso', 'hsv_controller', 'hsv_design', 'hsv_bag', 'foxglove-sdk',
    ],
    extras_require={'test': ['pytest', 'hsv_testing']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Running a scenario: scenarios, the compiled closed loop and batch engine, the offline '
        'runner, the node graph (supervisor, loopback DDS environment, recorder, live view), its '
        'results and the replay of its bags.'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'recorder_node = hsv_bringup.recorder:main',
        'hsv-simulate = hsv_bringup.offline:cli',
        'hsv-run = hsv_bringup.run:cli',
        'hsv-replay = hsv_bringup.replay:cli',
    ]},
)
