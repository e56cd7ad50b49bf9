#!/usr/bin/env python3
"""Run the weld stack: start every node as its own process, watch them, weld, report.

  make run                                   the built-in demo: replay a bundled bag, weld its
                                             seam on the software servo bus and simulated welder,
                                             print a summary and write a report
  tools/env.sh python weld_stack.py --bag FILE [--record OUT.mcap]
  tools/env.sh python weld_stack.py --camera /dev/video0 --hardware --port /dev/ttyUSB0 \\
      --torch-port /dev/ttyUSB1               a real cell: never welds without /weld/start
  tools/env.sh python weld_stack.py --only seam_detector,anfis_ik   part of the graph here

Exit codes: 0 weld done (or a run stopped cleanly), 1 a node process died, 2 refused to start
(bad argument, calibration or model file that does not match), 3 weld aborted (fault or e-stop),
4 the demo did not finish in --timeout, 130 interrupted (Ctrl-C / SIGTERM), after a clean
shutdown in every case: arc off first, then motion, then the other nodes.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import signal
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent
INSTALL = ROOT / 'ros2_ws' / 'install'
SOURCE = ROOT / 'ros2_ws' / 'src'
DEFAULT_BAG = ROOT / 'bags' / 'oblique.mcap'
DEFAULT_REPORT = ROOT / 'reports' / 'demo'

EXIT_REFUSED = 2   # the other exit codes belong to weld_supervisor, which runs the graph


class StackError(Exception):
    """The stack cannot start as asked; the text says what to change."""


@dataclasses.dataclass
class NodeSpec:
    """One process of the graph."""

    name: str                 # as in --only, and the ROS node name to wait for ('' = none)
    package: str
    executable: str
    args: list[str]
    ros_node: str = ''        # node name in the ROS graph, when it is a ROS node
    params: bool = True       # takes --ros-args --params-file <package config>


def executable_path(package: str, executable: str) -> pathlib.Path:
    path = INSTALL / package / 'lib' / package / executable
    if not path.exists():
        raise StackError(f'{package}/{executable} is not installed ({path}); run make setup')
    return path


def node_command(spec: NodeSpec, user_params: pathlib.Path | None,
                 overrides: dict[str, str]) -> list[str]:
    cmd = [sys.executable, str(executable_path(spec.package, spec.executable)), *spec.args]
    if spec.ros_node:
        ros = ['--ros-args', '-r', f'__node:={spec.ros_node}']
        config = SOURCE / spec.package / 'config' / f'{spec.executable}.yaml'
        if spec.params and config.is_file():
            ros += ['--params-file', str(config)]
        if user_params:
            ros += ['--params-file', str(user_params)]
        for key, value in overrides.items():
            ros += ['-p', f'{key}:={value}']
        cmd += ros
    return cmd


def build_graph(args: argparse.Namespace, run_dir: pathlib.Path) -> list[tuple[NodeSpec, dict]]:
    """The processes to start, in start order (hardware and driver first, camera last)."""
    servo_port = str(run_dir / 'ttyWELD0') if args.sim else args.port
    torch_port = str(run_dir / 'ttyTORCH0') if args.sim else args.torch_port
    graph: list[tuple[NodeSpec, dict]] = []
    if args.sim:
        graph.append((NodeSpec('servo_bus_sim', 'weld_sim', 'servo_bus_sim',
                               ['--link', servo_port, '--control', str(run_dir / 'bus.sock')]),
                      {}))
        graph.append((NodeSpec('welder_sim', 'weld_sim', 'welder_sim',
                               ['--link', torch_port, '--control', str(run_dir / 'welder.sock')]),
                      {}))
    # The simulated welder sits behind the same relay-board protocol as the real torch, so the
    # driver runs the hardware code path in simulation too; only the port names differ.
    driver = {'port': servo_port, 'torch_backend': 'relay', 'torch_port': torch_port,
              'auto_start': 'false'}
    graph.append((NodeSpec('weld_driver', 'weld_driver', 'weld_driver', [],
                           ros_node='weld_driver'), driver))
    graph.append((NodeSpec('trajectory_planner', 'weld_kinematics', 'trajectory_planner', [],
                           ros_node='trajectory_planner'),
                  {'travel_speed': str(args.travel_speed)} if args.travel_speed else {}))
    graph.append((NodeSpec('anfis_ik', 'weld_anfis', 'anfis_ik', [], ros_node='anfis_ik'), {}))
    graph.append((NodeSpec('seam_detector', 'weld_perception', 'seam_detector', [],
                           ros_node='seam_detector'), {}))
    if args.camera:
        graph.append((NodeSpec('camera_node', 'weld_perception', 'camera_node', [],
                               ros_node='camera_node'), {'source': args.camera}))
    else:
        player_args = [str(args.bag), '--loop', '--restamp']
        graph.append((NodeSpec('bag_player', 'weld_bags', 'bag_player', player_args,
                               ros_node='bag_player', params=False), {}))
    if args.record:
        graph.append((NodeSpec('bag_recorder', 'weld_bags', 'bag_recorder',
                               ['-o', str(args.record), '--all'], ros_node='bag_recorder',
                               params=False), {}))
    if args.only:
        wanted = set(args.only)
        known = {spec.name for spec, _ in graph}
        unknown = wanted - known
        if unknown:
            raise StackError(f'--only {",".join(sorted(unknown))}: not in this graph; '
                             f'nodes are {", ".join(spec.name for spec, _ in graph)}')
        graph = [(spec, ov) for spec, ov in graph if spec.name in wanted]
    return graph


def preflight(args: argparse.Namespace) -> None:
    """Refuse to start on a missing or mismatched file, naming it."""
    from weld_kinematics.arm_model import load_arm
    if args.hardware:
        if not args.port:
            raise StackError('--hardware needs --port (the servo bus, e.g. /dev/ttyUSB0)')
        if not args.torch_port:
            raise StackError('--hardware needs --torch-port (the torch relay board)')
    arm = load_arm()
    if args.bag is not None and not args.camera and not args.bag.is_file():
        raise StackError(f'--bag {args.bag}: no such file (bundled bags are in {ROOT / "bags"})')
    if args.params is not None and not args.params.is_file():
        raise StackError(f'--params {args.params}: no such file')
    from weld_anfis.ik_model import IKModel, default_model_file
    IKModel.load(default_model_file(), arm)     # refuses a model trained for another arm
    from weld_perception.camera_model import load_camera_model
    camera = load_camera_model()
    if abs(camera.plate_surface_z - arm.plate_surface_z) > 1e-6:
        raise StackError(f'calibration plate_surface_z {camera.plate_surface_z} m does not match '
                         f'the arm file {arm.source} ({arm.plate_surface_z} m)')


class Child:
    """A started node process; its output goes to a log file in the run folder."""

    def __init__(self, spec: NodeSpec, cmd: list[str], log_dir: pathlib.Path):
        self.spec = spec
        self.log_path = log_dir / f'{spec.name}.log'
        self._log = open(self.log_path, 'wb')
        # A session of its own: Ctrl-C reaches only this script, which stops the children in
        # a safe order (driver first, so the arc goes off before anything else stops).
        self.popen = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                      start_new_session=True, cwd=ROOT)

    def alive(self) -> bool:
        return self.popen.poll() is None

    def tail(self, lines: int = 15) -> str:
        self._log.flush()
        text = self.log_path.read_text(errors='replace').splitlines()
        return '\n'.join('    ' + line for line in text[-lines:])

    def stop(self, timeout: float) -> int | None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.send_signal(signal.SIGTERM)
                try:
                    self.popen.wait(3.0)
                except subprocess.TimeoutExpired:
                    os.killpg(self.popen.pid, signal.SIGKILL)
                    self.popen.wait(3.0)
        self._log.close()
        return self.popen.returncode


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='weld_stack.py', description=__doc__.split('\n\n')[0],
        epilog=__doc__.split('\n\n', 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--bag', type=pathlib.Path, default=None,
                        help=f'replay this MCAP bag as the camera (default {DEFAULT_BAG.name})')
    source.add_argument('--camera', metavar='DEVICE',
                        help='a live camera: /dev/videoN or anything OpenCV opens')
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--sim', action='store_true', default=True,
                      help='software servo bus and simulated welder (default)')
    mode.add_argument('--hardware', action='store_true',
                      help='real servos and torch; a weld starts only on /weld/start')
    parser.add_argument('--port', help='servo bus serial port in --hardware mode')
    parser.add_argument('--torch-port', help='torch relay board serial port in --hardware mode')
    parser.add_argument('--params', type=pathlib.Path,
                        help='a ROS parameter YAML passed to every node after its defaults')
    parser.add_argument('--only', type=lambda s: [x for x in s.split(',') if x],
                        help='start only these nodes here (comma-separated); the rest run '
                             'elsewhere in the same ROS domain')
    parser.add_argument('--record', type=pathlib.Path, metavar='FILE',
                        help='record every topic of the run to this rosbag2-layout MCAP file')
    parser.add_argument('--report', type=pathlib.Path, default=DEFAULT_REPORT, metavar='DIR',
                        help='where the weld report (summary.json, report.png) goes '
                             f'(default {DEFAULT_REPORT.relative_to(ROOT)})')
    parser.add_argument('--travel-speed', type=float, metavar='M_PER_S',
                        help='torch travel speed along the seam [m/s] (default: planner config)')
    parser.add_argument('--start', choices=('auto', 'operator'), default=None,
                        help="'auto': start the weld once the seam is stable (the sim default); "
                             "'operator': wait for /weld/start (always so with --hardware)")
    parser.add_argument('--stable-frames', type=int, default=5, metavar='N',
                        help='frames the seam filter must have combined before an auto start')
    parser.add_argument('--timeout', type=float, default=120.0, metavar='S',
                        help='give up on a weld that has not finished after this long [s]')
    parser.add_argument('--up-timeout', type=float, default=30.0, metavar='S',
                        help='how long to wait for every node to come up [s]')
    parser.add_argument('--status-period', type=float, default=1.0, metavar='S',
                        help='how often the live status line is printed when not on a tty [s]')
    args = parser.parse_args(argv)
    if args.hardware:
        args.sim = False
        if args.start == 'auto':
            parser.error('--start auto is refused with --hardware: an operator starts a weld')
        args.start = 'operator'
    elif args.start is None:
        args.start = 'auto'
    if not args.camera and args.bag is None:
        args.bag = DEFAULT_BAG
    if args.travel_speed is not None and not 0.0 < args.travel_speed <= 0.1:
        parser.error(f'--travel-speed {args.travel_speed}: must be in (0, 0.1] m/s')
    if args.stable_frames < 1:
        parser.error(f'--stable-frames {args.stable_frames}: must be at least 1')
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        preflight(args)
        run_dir = pathlib.Path(tempfile.mkdtemp(prefix='weld_stack_'))
        graph = build_graph(args, run_dir)
        commands = [(spec, node_command(spec, args.params, ov)) for spec, ov in graph]
    except StackError as exc:
        print(f'weld_stack: refused to start: {exc}', file=sys.stderr)
        return EXIT_REFUSED
    except Exception as exc:  # a model or calibration file that does not match, named in exc
        print(f'weld_stack: refused to start: {type(exc).__name__}: {exc}', file=sys.stderr)
        return EXIT_REFUSED
    from weld_supervisor import Supervisor
    return Supervisor(args, commands, run_dir, Child).run()


if __name__ == '__main__':
    sys.exit(main())
