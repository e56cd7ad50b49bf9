from glob import glob

from setuptools import find_packages, setup

package_name = 'weld_kinematics'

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
    description='Planning: closed-form inverse kinematics, Jacobian, and the constant-speed weld trajectory planner.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'trajectory_planner = weld_kinematics.trajectory_planner_node:main',
        ],
        'weld_node.parameters': [
            'trajectory_planner = weld_kinematics.node_parameters:TRAJECTORY_PLANNER',
        ],
    },
)
