#!/usr/bin/env python3
"""The weld stack's entry script: starts the node graph as separate processes.

Run through `make run` (or tools/env.sh python weld_stack.py) so the ROS 2 environment is set.
"""

import argparse
import importlib.metadata
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent
INSTALL = ROOT / 'ros2_ws' / 'install'


def available_nodes() -> dict[str, list[str]]:
    """Executables that colcon installed, by package."""
    nodes = {}
    for pkg_dir in sorted(INSTALL.glob('*/lib/*')):
        if pkg_dir.name != pkg_dir.parent.parent.name:
            continue
        exes = sorted(p.name for p in pkg_dir.iterdir() if p.is_file() and os.access(p, os.X_OK))
        nodes[pkg_dir.name] = exes
    return nodes


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.parse_args(argv)
    rclpy_version = importlib.metadata.version('ros-jazzy-rclpy')
    print(f'ROS 2 Jazzy rclpy {rclpy_version} (PyPI wheels), RMW '
          f"{os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)')}, "
          f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0 (default)')}")
    import weld_msgs.msg
    types = sorted(n for n in dir(weld_msgs.msg) if n[0].isupper())
    print(f'weld_msgs interfaces: {", ".join(types)}')
    nodes = available_nodes()
    for pkg in ('weld_perception', 'weld_kinematics', 'weld_anfis', 'weld_driver'):
        exes = nodes.get(pkg, [])
        print(f'{pkg}: {", ".join(exes) if exes else "no nodes yet"}')
    print('The demo graph is not assembled yet: the nodes above are all that exist.')
    return 0


if __name__ == '__main__':
    sys.exit(main())
