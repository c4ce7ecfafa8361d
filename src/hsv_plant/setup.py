from setuptools import setup

package_name = 'hsv_plant'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: ['data/*.npz']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=[
        'setuptools', 'numpy', 'numba', 'hsv_msgs_py', 'ambiance',
    ],
    extras_require={'test': ['pytest', 'hsv_testing']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Winged-cone hypersonic vehicle pitch-plane plant: kernels of eq. (1)-(2), US76 table, '
        'RK4 simulator and the plant node (owns /clock).'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'plant_node = hsv_plant.node:main',
    ]},
)
