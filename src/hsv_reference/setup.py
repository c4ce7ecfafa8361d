from setuptools import setup

package_name = 'hsv_reference'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    package_data={package_name: []},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'hsv_msgs_py'],
    zip_safe=True,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description='Reentry pitch reference trajectories with analytic derivatives, and the reference node.',
    license='Apache-2.0',
    entry_points={'console_scripts': ['reference_node = hsv_reference.node:main']},
)
