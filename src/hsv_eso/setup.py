from setuptools import setup

package_name = 'hsv_eso'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    package_data={package_name: []},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'hsv_msgs_py', 'hsv_plant'],
    zip_safe=True,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description='Third-order linear extended state observer (paper eq. 15), discrete forms, and the ESO node.',
    license='Apache-2.0',
    entry_points={'console_scripts': ['eso_node = hsv_eso.node:main']},
)
