from setuptools import setup

package_name = 'hsv_msgs_py'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: []},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'numba', 'pyyaml'],
    extras_require={'test': ['pytest', 'hsv_testing']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Topic contract (names, standard message types, QoS, CDR codecs), validated config '
        'dataclasses, shared kernels, node plumbing and exit codes of the HSV pitch autopilot.'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
