from setuptools import setup

package_name = 'hsv_eso'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: []},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'numba', 'hsv_msgs_py'],
    extras_require={'test': ['pytest', 'hsv_testing']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Extended state observer of eq. (15) (discrete ZOH-current and Euler forms, kernels) and '
        'the ESO node.'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': ['eso_node = hsv_eso.node:main']},
)
