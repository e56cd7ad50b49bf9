"""The process graph of a run: which nodes start, in which order (simulators and driver first,
the camera source last), with which arguments and parameter overrides."""

from __future__ import annotations

import os
import pathlib
from typing import Mapping

from weld_supervisor.errors import StackError
from weld_supervisor.options import StackOptions
from weld_supervisor.processes import NodeSpec

Graph = list[tuple[NodeSpec, dict[str, str]]]   # (process, its -p overrides), in start order
RELAY_EVENTS = 'relay_events.jsonl'   # relay_guard's log of every relay switch, in the run dir
# The nodes that make or take a plan message; they get the run id (parameter run_id) and take
# only their own run's messages (weld_node.run_id).
RUN_NODES = ('seam_detector', 'anfis_ik', 'trajectory_planner', 'weld_driver')
# Where the system refuses real-time priority (no CAP_SYS_NICE), the servo bus loop, its
# simulator and the relay guard still win the cores against the camera, the perception and the
# planning: those run this much nicer (a late frame costs nothing, a late bus period an abort).
NICE_BACKGROUND = 5
BACKGROUND_NODES = ('trajectory_planner', 'anfis_ik', 'seam_detector', 'camera_sim',
                    'camera_node', 'bag_player', 'bag_recorder')
# With tracking, seam_detector is on a control path (frame -> seam ahead of the torch ->
# correction in the bus process): it runs at normal priority instead, and its time-critical
# thread raises itself while a weld is tracked (weld_node.realtime.LEVEL_TRACKING, bursts of a
# few ms), as do the driver's correction thread and camera_sim's frame hand-over. No whole
# process is raised: with camera_sim (its renderer ~70 % of a core), seam_detector and
# weld_driver at nice -10, a tracked weld beside two busy loops aborted with no status packet
# for 81 ms. The kernel workers that carry the servo pty's bytes run at nice 0 and were traced
# waiting up to 65 ms beside the busy loops even without it (weld_driver.control_loop holds a
# silent bus for that reason).
LATENCY_NODES = ('seam_detector',)
# The processes that publish raw camera frames (1.3 MB at 1280x1024) get a Fast DDS profile
# with a shared-memory segment large enough for a frame (config/fastdds_camera_publisher.xml
# says why); every other node and the entry script one that only announces each participant
# for longer when it starts (config/fastdds_stack.xml: found in 0.1 s, not 2.5-3 s). Neither
# when the user chose a profile of their own.
CAMERA_PUBLISHERS = ('camera_sim', 'camera_node', 'bag_player')
FASTDDS_PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
# the variables in which a user names a profile of their own (Fast DDS reads either)
USER_PROFILE_ENVS = (FASTDDS_PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE')
SHM_FREE_NEEDED = 256 * 2**20   # [bytes] free in /dev/shm for the 8 MB segment to be asked for


FASTDDS_PROFILES = ('fastdds_stack.xml', 'fastdds_camera_publisher.xml')


def fastdds_profile_env(camera: bool = False, shm: str = '/dev/shm',
                        environ: Mapping[str, str] = os.environ) -> dict[str, str]:
    """The environment added to a process of the stack: the large-frame Fast DDS profile for a
    camera publisher (the stack's profile instead when /dev/shm is small: a container's 64 MB
    default), the stack's profile for any other; nothing when environ (the user's) names a
    profile of theirs (it is kept; one of these two, as the entry script sets for itself, is
    not the user's)."""
    config = _config_dir()
    ours = {config / n for n in FASTDDS_PROFILES}
    if any(environ.get(v) and pathlib.Path(environ[v]) not in ours for v in USER_PROFILE_ENVS):
        return {}
    name = FASTDDS_PROFILES[0]
    if camera:
        try:
            free = os.statvfs(shm)
            if free.f_bavail * free.f_frsize >= SHM_FREE_NEEDED:
                name = FASTDDS_PROFILES[1]
        except OSError:
            pass
    return {FASTDDS_PROFILE_ENV: str(config / name)}


def _config_dir() -> pathlib.Path:
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory('weld_supervisor')) / 'config'


def build_graph(options: StackOptions, run_dir: pathlib.Path) -> Graph:
    """The processes to start, in start order (hardware and driver first, camera last)."""
    servo_port = str(run_dir / 'ttyWELD0') if options.sim else options.port
    board_port = str(run_dir / 'ttyBOARD0') if options.sim else options.torch_port
    torch_port = str(run_dir / 'ttyTORCH0')      # relay_guard's pty, in both modes
    graph: Graph = []
    if options.sim:
        graph.append((NodeSpec('servo_bus_sim', 'weld_sim', 'servo_bus_sim',
                               ['--link', servo_port, '--control', str(run_dir / 'bus.sock')]),
                      {}))
        graph.append((NodeSpec('welder_sim', 'weld_sim', 'welder_sim',
                               ['--link', board_port, '--control', str(run_dir / 'welder.sock')]),
                      {}))
    # The guard of the arc owns the relay board and is not the process most likely to die with
    # it: the driver talks to the board through relay_guard's pty, which opens every relay when
    # the driver stops refreshing, closes the pty (dies) or this script dies.
    graph.append((NodeSpec('relay_guard', 'weld_driver', 'relay_guard',
                           ['--board', board_port, '--link', torch_port,
                            '--events', str(run_dir / RELAY_EVENTS)]), {}))
    # The simulated welder sits behind the same relay-board protocol as the real torch, so the
    # driver runs the hardware code path in simulation too; only the port names differ.
    driver = {'port': servo_port, 'torch_backend': 'relay', 'torch_port': torch_port,
              'auto_start': 'false'}
    if options.tracking:       # the detector measures the seam ahead of the torch, the driver
        driver['tracking'] = 'true'          # corrects the rest of the plan by it
    graph.append((NodeSpec('weld_driver', 'weld_driver', 'weld_driver', [],
                           ros_node='weld_driver'), driver))
    graph.append((NodeSpec('trajectory_planner', 'weld_kinematics', 'trajectory_planner', [],
                           ros_node='trajectory_planner'),
                  {'travel_speed': str(options.travel_speed)} if options.travel_speed else {}))
    graph.append((NodeSpec('anfis_ik', 'weld_anfis', 'anfis_ik', [], ros_node='anfis_ik'), {}))
    graph.append((NodeSpec('seam_detector', 'weld_perception', 'seam_detector', [],
                           ros_node='seam_detector'),
                  {'tracking': 'true'} if options.tracking else {}))
    if options.scenario:
        graph.append((NodeSpec('camera_sim', 'weld_sim', 'camera_sim', [],
                               ros_node='camera_sim'), {'scenario': str(options.scenario)}))
    elif options.camera:
        graph.append((NodeSpec('camera_node', 'weld_perception', 'camera_node', [],
                               ros_node='camera_node'), {'source': options.camera}))
    else:
        player_args = [str(options.bag), '--loop', '--restamp']
        graph.append((NodeSpec('bag_player', 'weld_bags', 'bag_player', player_args,
                               ros_node='bag_player', params=False), {}))
    if options.record:
        graph.append((NodeSpec('bag_recorder', 'weld_bags', 'bag_recorder',
                               ['-o', str(options.record), '--all',
                                *(['--overwrite'] if options.overwrite else [])],
                               ros_node='bag_recorder',
                               params=False), {}))
    for spec, _ in graph:
        if spec.name in BACKGROUND_NODES and not (options.tracking and
                                                  spec.name in LATENCY_NODES):
            spec.nice = NICE_BACKGROUND
        if spec.ros_node:
            spec.env.update(fastdds_profile_env(camera=spec.name in CAMERA_PUBLISHERS))
    if options.run_id:
        for spec, overrides in graph:
            if spec.name in RUN_NODES:
                overrides['run_id'] = options.run_id
    if options.only:
        wanted = set(options.only)
        if 'weld_driver' in wanted:
            wanted.add('relay_guard')    # the driver's torch port is the guard's pty
        known = {spec.name for spec, _ in graph}
        unknown = wanted - known
        if unknown:
            raise StackError(f'--only {",".join(sorted(unknown))}: not in this graph; '
                             f'nodes are {", ".join(spec.name for spec, _ in graph)}')
        graph = [(spec, ov) for spec, ov in graph if spec.name in wanted]
    return graph
