from setuptools import setup

package_name = 'hsv_studies'

setup(
    name=package_name,
    version='0.2.0',
    packages=[package_name],
    package_data={package_name: ['dispersions/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=[
        'setuptools', 'numpy', 'numba', 'scipy', 'pyyaml', 'matplotlib', 'hsv_msgs_py', 'hsv_bag',
        'hsv_controller', 'hsv_bringup', 'distributed',
    ],
    extras_require={'test': ['pytest', 'hsv_testing']},
    zip_safe=False,
    maintainer='HSV GNC team',
    maintainer_email='gnc@example.com',
    description=(
        'Studies over runs: compare, the paper reproduction, dispersion campaigns with paired '
        'statistics, the worst-case search and Dask execution.'
    ),
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'hsv-compare = hsv_studies.compare:cli',
        'hsv-reproduce = hsv_studies.reproduce:cli',
        'hsv-campaign = hsv_studies.campaign:cli',
        'hsv-tune = hsv_studies.tune:cli',
    ]},
)
