from glob import glob

from setuptools import find_packages, setup

package_name = 'weld_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Weld Stack Maintainers',
    maintainer_email='maintainers@weld-stack.org',
    description='The simulated cell: rendered camera scenes and bag generation, the live '
                'simulated camera, the software Dynamixel servo bus, the simulated welder and '
                'their fault control.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'servo_bus_sim = weld_sim.servo_bus_sim:main',
            'welder_sim = weld_sim.welder_sim:main',
            'make_bags = weld_sim.make_bags:main',
            'camera_sim = weld_sim.camera_sim_node:main',
        ],
        'weld_node.parameters': [
            'camera_sim = weld_sim.node_parameters:CAMERA_SIM',
        ],
    },
)
