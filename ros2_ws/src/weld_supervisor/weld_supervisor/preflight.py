"""Pre-flight checks: refuse to start on a missing or mismatched file or option, naming it,
before any process runs (the run then exits 2)."""

from __future__ import annotations

import os
import pathlib

import numpy as np

from weld_supervisor.errors import StackError
from weld_supervisor.options import StackOptions


def preflight(options: StackOptions, bundled_bags: pathlib.Path | None = None) -> None:
    """Raise StackError (or the loader's own error, which names the file) when the stack cannot
    start as asked; bundled_bags is the folder named when a bag is missing."""
    from weld_geometry.arm_model import load_arm
    if options.hardware:
        if not options.port:
            raise StackError('--hardware needs --port (the servo bus, e.g. /dev/ttyUSB0)')
        if not options.torch_port:
            raise StackError('--hardware needs --torch-port (the torch relay board)')
    arm = load_arm()
    if options.bag is not None and not options.camera and not options.bag.is_file():
        where = f' (bundled bags are in {bundled_bags})' if bundled_bags else ''
        raise StackError(f'--bag {options.bag}: no such file{where}')
    if options.bag is not None and not options.camera:
        check_camera_bag(options.bag)
    if options.params is not None and not options.params.is_file():
        raise StackError(f'--params {options.params}: no such file')
    if options.params is not None:      # every key known, of its type, in range (the tables)
        from weld_node.parameters import check_params_file
        problems = check_params_file(options.params)
        if problems:
            raise StackError(f'--params {options.params}: {len(problems)} setting(s) refused:'
                             + '\n  '.join(['', *problems]))
    check_output_paths(options)
    discovery_wait()            # a bad $WELD_STACK_DOMAIN_CHECK_S is refused here, named
    from weld_anfis.ik_model import IKModel, default_model_file
    IKModel.load(default_model_file(), arm)     # refuses a model trained for another arm
    camera = _check_calibration(options)
    if options.scenario is not None:
        check_scenario(options.scenario, camera)
    from weld_geometry.errors import ArmFileError
    try:                    # the arm file owns the plate plane; the calibration must agree
        arm.check_plate_surface_z(camera.plate_surface_z, 'the seam detector calibration')
    except ArmFileError as exc:
        raise StackError(str(exc)) from None


IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')
IMAGES_TRIED = 5            # decode up to this many images of the bag before refusing it


def check_camera_bag(path: pathlib.Path) -> None:
    """Refuse a --bag that cannot feed the seam detector: not a bag, no camera image topic, or
    no image among its first IMAGES_TRIED that decodes (otherwise the run would wait for a seam
    that never comes)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CompressedImage, Image
    from weld_bags import BagError, BagReader
    from weld_perception.image_conversion import compressed_to_array, image_to_array
    try:
        reader = BagReader(path)
        if not reader.complete:
            reader.scan()
    except BagError as exc:
        raise StackError(f'--bag {path}: {exc}') from None
    topics = sorted(t for t, info in reader.topics.items() if info.type in IMAGE_TYPES)
    if not topics or not any(reader.topics[t].message_count for t in topics):
        raise StackError(f'--bag {path}: no camera images in it (topics: '
                         f'{", ".join(sorted(reader.topics)) or "none"}); the seam detector '
                         'needs sensor_msgs/Image or CompressedImage')
    problem = ''
    for k, m in enumerate(reader.messages(topics)):
        if k >= IMAGES_TRIED:
            break
        try:
            if m.type == 'sensor_msgs/msg/CompressedImage':
                compressed_to_array(deserialize_message(m.data, CompressedImage), mono=True)
            else:
                image_to_array(deserialize_message(m.data, Image))
            return
        except Exception as exc:     # ImageConversionError, or rclpy's bare RuntimeError
            problem = f'{m.topic}: {exc}'
    raise StackError(f'--bag {path}: none of its first {IMAGES_TRIED} camera images is '
                     f'usable ({problem or "no image message could be read"})')


def node_parameters(params_file: pathlib.Path, node: str) -> dict:
    """The parameters a ROS parameter YAML gives one node: its '/**' block, then its own
    ('node' or '/node'), as rcl applies them.

    :raises StackError: the file is not YAML or not a ROS parameter file
    """
    import yaml
    try:
        data = yaml.safe_load(params_file.read_text()) or {}
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
        raise StackError(f'--params {params_file}: not a readable YAML file ({exc})') from None
    if not isinstance(data, dict):
        raise StackError(f'--params {params_file}: expected node names at the top level')
    merged: dict = {}
    for key in ('/**', '**', node, f'/{node}'):
        block = data.get(key)
        if isinstance(block, dict) and isinstance(block.get('ros__parameters'), dict):
            merged.update(block['ros__parameters'])
    return merged


def _check_calibration(options: StackOptions):
    """The camera seam_detector will load: its calibration_file from --params (missing,
    unreadable or incomplete: StackError naming it), else the package camera. camera_node's
    calibration_file (with --camera) must load too."""
    from weld_perception.camera_model import load_calibration, load_camera_model
    from weld_perception.errors import PerceptionError
    params = node_parameters(options.params, 'seam_detector') if options.params else {}
    calibration = str(params.get('calibration_file') or '')
    try:
        camera = load_calibration(calibration) if calibration else load_camera_model()
    except PerceptionError as exc:
        where = f'--params {options.params}: seam_detector calibration_file' if calibration \
            else 'the package camera calibration'
        raise StackError(f'{where}: {exc}') from None
    if options.camera and options.params:
        info = str(node_parameters(options.params, 'camera_node').get('calibration_file')
                   or '')
        if info:
            try:
                load_camera_model(camera_info=info)
            except PerceptionError as exc:
                raise StackError(f'--params {options.params}: camera_node calibration_file: '
                                 f'{exc}') from None
    return camera


SCENARIO_CAMERA_TOLERANCE_PX = 0.5   # [px] the simulated camera and the detector's must agree


def check_scenario(path: pathlib.Path, camera) -> None:
    """Refuse a --scenario that does not load (weld_sim.cell_scenario names the file, key and
    value), or that renders through another camera than the one seam_detector calibrates with:
    the detector would measure the seam through the wrong camera, millimetres off."""
    from weld_perception.camera_model import camera_disagreement_px
    from weld_sim.cell_scenario import load_scenario
    from weld_sim.errors import SimError
    if not path.is_file():
        raise StackError(f'--scenario {path}: no such file')
    try:
        scenario = load_scenario(path)
    except SimError as exc:
        raise StackError(f'--scenario {exc}') from None
    plate = scenario.seam_at(0.0)
    apart = max(camera_disagreement_px(scenario.camera, camera),
                float(np.max(np.linalg.norm(scenario.camera.project(plate)
                                            - camera.project(plate), axis=-1))))
    if not apart <= SCENARIO_CAMERA_TOLERANCE_PX:
        raise StackError(f'--scenario {path}: it renders through camera '
                         f"{scenario.camera_file or 'weld_perception default'}, which is "
                         f'{apart:.2f} px from the camera seam_detector uses (tolerance '
                         f'{SCENARIO_CAMERA_TOLERANCE_PX} px): give seam_detector the same '
                         'calibration_file in --params')


DISCOVERY_WAIT_S = 3.0   # [s] how long the graph is watched for nodes of another stack
DISCOVERY_WAIT_ENV = 'WELD_STACK_DOMAIN_CHECK_S'


def discovery_wait() -> float:
    """[s] how long the entry script watches the ROS graph for another stack's nodes:
    DISCOVERY_WAIT_S, or $WELD_STACK_DOMAIN_CHECK_S (the test suite, whose every run has a
    ROS domain of its own, shortens it; its test of a second stack keeps the default).

    :raises StackError: naming the variable when it is not a number in [0, 60]
    """
    text = os.environ.get(DISCOVERY_WAIT_ENV, '')
    if not text:
        return DISCOVERY_WAIT_S
    try:
        value = float(text)
    except ValueError:
        value = float('nan')
    if not 0.0 <= value <= 60.0:
        raise StackError(f'{DISCOVERY_WAIT_ENV}={text!r}: expected seconds in [0, 60]')
    return value


def nodes_already_running(node, names: set[str], wait: float = DISCOVERY_WAIT_S,
                          step: float = 0.1) -> list[str]:
    """The nodes among names that already run in node's ROS domain, seen within wait [s].

    DDS discovery of a remote participant takes a moment; wait is that moment (Fast DDS on one
    host or a LAN usually answers within 1 s, but 1.5 s once missed a whole welding stack on a
    loaded host). The whole wait is taken, so that every node found is named, not only the
    first one discovered.
    """
    import time
    deadline = time.monotonic() + wait
    found: set[str] = set()
    while True:
        found |= names & {name for name, _ in node.get_node_names_and_namespaces()}
        if time.monotonic() >= deadline:
            return sorted(found)
        time.sleep(step)


def _writable_folder(folder: pathlib.Path, option: str) -> None:
    """Make folder (and its parents) and write a probe file in it, or raise StackError naming
    option and folder. A real write: os.access() says yes to root on a read-only mount."""
    import tempfile
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix='.weld_stack_probe_'):
            pass
    except OSError as exc:
        raise StackError(f'{option}: cannot write into {folder} ({exc.strerror or exc})') \
            from None


def check_output_paths(options: StackOptions) -> None:
    """The report folder can be written; a recording overwrites nothing unless --overwrite,
    and never the bag being played."""
    if options.report is not None:
        report = pathlib.Path(options.report)
        if report.exists() and not report.is_dir():
            raise StackError(f'--report {report}: is a file, not a folder')
        _writable_folder(report, f'--report {report}')
    if options.record is not None:
        record = pathlib.Path(options.record)
        playing = options.bag if options.bag is not None and not options.camera else None
        if playing is not None and record.exists() and playing.exists() \
                and record.resolve() == playing.resolve():
            # Even with --overwrite: the player would read what the recorder truncates.
            raise StackError(f'--record {record}: is the bag being played (--bag); record to '
                             'another file')
        if record.is_dir():
            raise StackError(f'--record {record}: is a folder; give a file name (.mcap)')
        if record.exists() and not options.overwrite:
            raise StackError(f'--record {record}: exists; give another file name, or '
                             '--overwrite to replace it')
        _writable_folder(record.parent, f'--record {record}')
