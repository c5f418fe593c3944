from setuptools import setup

package_name = 'sea_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name, package_name + '.bench'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='SEA stack maintainers',
    maintainer_email='maintainers@sea-stack.invalid',
    description='Brings the SEA stack up without ros2 launch: node processes, a client node, the lockstep demo and the benchmark.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sea_study = sea_bringup.study:main',
            'sea_bench = sea_bringup.bench.cli:main',
            'sea_experiment = sea_bringup.experiment:main',
            'sea_pingpong = sea_bringup.pingpong:main',
            'sea_foxglove = sea_bringup.foxglove_bridge:main',
        ],
    },
)
