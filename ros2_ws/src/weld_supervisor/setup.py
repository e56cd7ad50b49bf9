from setuptools import find_packages, setup

package_name = 'weld_supervisor'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/fastdds_camera_publisher.xml',
                                                'config/fastdds_stack.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Weld Stack Maintainers',
    maintainer_email='maintainers@weld-stack.org',
    description='The machinery of the weld_stack.py entry script: process graph, node '
                'processes, pre-flight checks, monitor node, records, supervisor, report.',
    license='Apache-2.0',
)
