from setuptools import setup

package_name = 'hsv_testing'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: []},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'pytest'],
    extras_require={'test': ['pytest']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Public test helpers: compiled kernels against their plain-Python form, broken bags, '
        'and launch_testing habits for pytest on the process supervisor.'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
