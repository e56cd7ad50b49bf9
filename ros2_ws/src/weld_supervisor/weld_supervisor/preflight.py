"""Pre-flight checks: refuse to start on a missing or mismatched file or option, naming it,
before any process runs (the run then exits 2)."""

from __future__ import annotations

import pathlib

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
    if options.params is not None and not options.params.is_file():
        raise StackError(f'--params {options.params}: no such file')
    if options.params is not None:      # every key known, of its type, in range (the tables)
        from weld_node.parameters import check_params_file
        problems = check_params_file(options.params)
        if problems:
            raise StackError(f'--params {options.params}: {len(problems)} setting(s) refused:'
                             + '\n  '.join(['', *problems]))
    from weld_anfis.ik_model import IKModel, default_model_file
    IKModel.load(default_model_file(), arm)     # refuses a model trained for another arm
    camera = _check_calibration(options)
    from weld_geometry.errors import ArmFileError
    try:                    # the arm file owns the plate plane; the calibration must agree
        arm.check_plate_surface_z(camera.plate_surface_z, 'the seam detector calibration')
    except ArmFileError as exc:
        raise StackError(str(exc)) from None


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
