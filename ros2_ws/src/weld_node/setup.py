from setuptools import find_packages, setup

package_name = 'weld_node'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Weld Stack Maintainers',
    maintainer_email='maintainers@weld-stack.org',
    description='Parameter tables and run_node(), shared by every node of the weld stack.',
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
