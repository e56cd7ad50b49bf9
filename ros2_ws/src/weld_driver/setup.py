from glob import glob

from setuptools import find_packages, setup

package_name = 'weld_driver'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Weld Stack Maintainers',
    maintainer_email='maintainers@weld-stack.org',
    description='Dynamixel servo bus (Protocol 2.0) and MIG torch with safety interlocks.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'weld_driver = weld_driver.driver_node:main',
            'relay_guard = weld_driver.relay_guard:main',
        ],
        'weld_node.parameters': [
            'weld_driver = weld_driver.node_parameters:WELD_DRIVER',
        ],
    },
)
