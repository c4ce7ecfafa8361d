from setuptools import setup

package_name = 'hsv_design'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: []},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=[
        'setuptools', 'numpy', 'numba', 'scipy', 'hsv_msgs_py', 'hsv_plant', 'hsv_reference',
        'hsv_eso', 'hsv_controller',
    ],
    extras_require={'test': ['pytest', 'hsv_testing']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Design-time work on the vehicle, the reference and the laws together: trim, '
        'linearisation a1..a7, the nominal trajectory and the b0 = a4 design schedule, the '
        'initial state of a run, ADRC gain tuning; hsv-trim and hsv-tune-adrc.'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'hsv-trim = hsv_design.cli:cli',
        'hsv-tune-adrc = hsv_design.tuning:cli',
    ]},
)
