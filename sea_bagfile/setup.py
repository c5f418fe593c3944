from setuptools import setup

package_name = 'sea_bagfile'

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
    description='ROS-free rosbag2/MCAP bag library of the SEA stack: format, writer, reader, '
                'cut files, stamps, and a columnar (numpy) reader.',
    license='Apache-2.0',
)
