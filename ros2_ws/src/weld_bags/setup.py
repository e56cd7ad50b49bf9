from glob import glob

from setuptools import find_packages, setup

package_name = 'weld_bags'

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
    description='rosbag2-layout MCAP bags: reader, writer, message type lookup, player and recorder.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bag_player = weld_bags.bag_player:main',
            'bag_recorder = weld_bags.bag_recorder:main',
            'bag_recover = weld_bags.bag_recover:main',
        ],
        'weld_node.parameters': [
            'bag_player = weld_bags.node_parameters:BAG_PLAYER',
            'bag_recorder = weld_bags.node_parameters:BAG_RECORDER',
        ],
    },
)
