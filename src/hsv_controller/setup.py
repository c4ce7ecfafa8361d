from setuptools import setup

package_name = 'hsv_controller'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: ['gains/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=[
        'setuptools', 'numpy', 'numba', 'pyyaml', 'hsv_msgs_py',
    ],
    extras_require={'test': ['pytest', 'hsv_testing']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Adaptive backstepping (eqs. 21-26) and ADRC (eq. 36) pitch laws (kernels), gain tables and'
        ' the controller node.'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'controller_node = hsv_controller.node:main',
    ]},
)
