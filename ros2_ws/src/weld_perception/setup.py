from glob import glob

from setuptools import find_packages, setup

package_name = 'weld_perception'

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
    description='Seam detection in camera images, camera calibration to the robot frame, the camera node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'seam_detector = weld_perception.seam_detector_node:main',
            'camera_node = weld_perception.camera_node:main',
            'weld-seam = weld_perception.seam_cli:main',
        ],
        'weld_node.parameters': [
            'seam_detector = weld_perception.node_parameters:SEAM_DETECTOR',
            'camera_node = weld_perception.node_parameters:CAMERA_NODE',
        ],
    },
)
