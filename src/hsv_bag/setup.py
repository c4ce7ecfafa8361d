from setuptools import setup

package_name = 'hsv_bag'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: []},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'pyyaml', 'rosbags', 'hsv_msgs_py', 'backports.zstd'],
    extras_require={'test': ['pytest', 'hsv_testing']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Run bags as rosbag2 writes them (MCAP with CRCs, metadata version 9), recovery and '
        'inspect.'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'hsv-inspect = hsv_bag.inspect:cli',
        'hsv-bag-recover = hsv_bag.recover:cli',
    ]},
)
