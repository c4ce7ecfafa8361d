from setuptools import setup

package_name = 'hsv_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    package_data={package_name: ['scenarios/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'pyyaml', 'rosbags', 'matplotlib', 'hsv_msgs_py', 'hsv_plant', 'hsv_reference', 'hsv_eso', 'hsv_controller'],
    zip_safe=True,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description='Scenarios, the offline closed-loop runner, the recorder and run orchestration, metrics and bag tools.',
    license='Apache-2.0',
    entry_points={'console_scripts': ['recorder_node = hsv_bringup.recorder:main', 'hsv-simulate = hsv_bringup.offline:main', 'hsv-run = hsv_bringup.run:main', 'hsv-compare = hsv_bringup.compare:main', 'hsv-inspect = hsv_bringup.inspect:main', 'hsv-replay = hsv_bringup.replay:main']},
)
