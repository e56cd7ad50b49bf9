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
    from weld_anfis.ik_model import IKModel, default_model_file
    IKModel.load(default_model_file(), arm)     # refuses a model trained for another arm
    from weld_perception.camera_model import load_camera_model
    camera = load_camera_model()
    if abs(camera.plate_surface_z - arm.plate_surface_z) > 1e-6:
        raise StackError(f'calibration plate_surface_z {camera.plate_surface_z} m does not match '
                         f'the arm file {arm.source} ({arm.plate_surface_z} m)')
