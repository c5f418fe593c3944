from setuptools import setup

package_name = 'sea_bag'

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
    description='sea_record: records the SEA stack\'s topics into a rosbag2 bag (MCAP storage, '
                'Jazzy metadata) without rosbag2.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sea_record = sea_bag.recorder:main',
            'sea_bag = sea_bag.cli:main',
        ],
    },
)
