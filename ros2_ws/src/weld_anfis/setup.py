from glob import glob

from setuptools import find_packages, setup

package_name = 'weld_anfis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
        ('share/' + package_name + '/models', glob('models/*.anfis.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Weld Stack Maintainers',
    maintainer_email='maintainers@weld-stack.org',
    description='ANFIS inverse kinematics: training from the forward kinematics, model files, and the anfis_ik node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'anfis_ik = weld_anfis.anfis_ik_node:main',
            'weld-anfis-train = weld_anfis.train:main',
        ],
        'weld_node.parameters': [
            'anfis_ik = weld_anfis.node_parameters:ANFIS_IK',
        ],
    },
)
