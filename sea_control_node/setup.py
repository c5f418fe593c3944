from setuptools import setup

package_name = 'sea_control_node'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='SEA stack maintainers',
    maintainer_email='maintainers@sea-stack.invalid',
    description='ROS 2 node of the SEA impedance + DOB controller.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sea_control_node = sea_control_node.node:main',
        ],
    },
)
