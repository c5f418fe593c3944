from setuptools import setup

package_name = 'sea_analysis'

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
    description='sea_analyze: step metrics of a recorded SEA run against the desired impedance '
                'and the closed-loop model, read from the bag without ROS; sea_map: the '
                'stability and passivity map over the impedance gains.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sea_analyze = sea_analysis.analyze:main',
            'sea_map = sea_analysis.map:main',
        ],
    },
)
