"""The parameter tables of the seam_detector and camera_node nodes (pure: no rclpy).

The detector's and the temporal filter's settings take their defaults from the cores'
own definitions (DetectorConfig's fields, TemporalFilter's arguments), so each default is
written once; the ranges, units and descriptions are here. config/seam_detector.yaml and
config/camera_node.yaml are tested to hold these defaults.
"""

import dataclasses
import inspect

from weld_node.parameters import ParameterTable, boolean, double, integer, string
from weld_node.run_id import RUN_ID

from weld_perception.seam_detector import DetectorConfig
from weld_perception.temporal_filter import TemporalFilter

_DETECTOR = {f.name: f.default for f in dataclasses.fields(DetectorConfig)}
_FILTER = {name: p.default for name, p in
           inspect.signature(TemporalFilter.__init__).parameters.items()}

#: seam_detector parameters that are DetectorConfig fields of the same name.
DETECTOR_FIELDS = ('polarity', 'max_gap_px', 'min_length_frac', 'min_contrast',
                   'coarse_contrast', 'station_step_px', 'coarse_size')

SEAM_DETECTOR = ParameterTable('seam_detector', [
    string('calibration_file', '', "calibration file (camera_info YAML + extrinsics block); "
           "'' = the package's config/camera_info.yaml and config/camera_extrinsics.yaml",
           read_only=True),
    string('intrinsics_source', 'file',
           "'file': intrinsics from the calibration file; a /camera/camera_info is only "
           'checked against it (beyond camera_info_tolerance_px: no detection). '
           "'topic': intrinsics from /camera/camera_info (no detection until one arrives); "
           'the pose over base_link always comes from the file', read_only=True,
           choices=('file', 'topic')),
    double('camera_info_tolerance_px', 1.0, 'px', 0.01, 100.0,
           'largest disagreement of a /camera/camera_info with the calibration file over the '
           'image (where both put the same ray)'),
    string('polarity', _DETECTOR['polarity'],
           "'dark': the gap is darker than the plates (black top-hat); 'bright': a bright "
           'bead or backlit gap (white top-hat)', choices=('dark', 'bright')),
    double('max_gap_px', _DETECTOR['max_gap_px'], 'px', 2.0, 200.0, 'widest gap expected'),
    double('min_length_frac', _DETECTOR['min_length_frac'], '1', 0.05, 1.0,
           'shortest joint as a fraction of the image short side'),
    double('min_contrast', _DETECTOR['min_contrast'], '1', 0.02, 0.95,
           'the gap must be darker than both plates by this fraction of their grey level'),
    double('coarse_contrast', _DETECTOR['coarse_contrast'], '1', 0.02, 0.95,
           'line-strength threshold of the coarse search'),
    double('station_step_px', _DETECTOR['station_step_px'], 'px', 2.0, 64.0,
           'spacing of the full-resolution profiles along the seam'),
    integer('coarse_size', _DETECTOR['coarse_size'], 'px', 64, 4096,
            'long side of the coarse search image'),
    integer('redetect_period', 300, 'frames', 1, 100000,
            'frames between full searches while a known seam is tracked (tracking '
            're-measures only along it); 1 = always search'),
    integer('temporal_window', _FILTER['window'], 'frames', 1, 100,
            'detections combined by the temporal filter'),
    double('outlier_px', _FILTER['outlier_px'], 'px', 0.5, 500.0,
           'a detection this far (mean) from the filtered seam is a single-frame outlier'),
    integer('hold_frames', _FILTER['hold_frames'], 'frames', 0, 1000,
            'frames without a seam during which the filtered seam is kept'),
    double('seam_image_scale', 0.5, '1', 0.05, 1.0,
           'size of /weld/seam_image relative to the camera image'),
    double('diagnostics_period', 1.0, 's', 0.1, 60.0, 'period of /diagnostics'),
    RUN_ID,
], config_file='weld_perception/config/seam_detector.yaml')

CAMERA_NODE = ParameterTable('camera_node', [
    string('source', '/dev/video0', 'what OpenCV opens: device index, /dev/videoN, video file '
           'or pipeline', read_only=True),
    integer('width', 1280, 'px', 16, 8192, 'published image width (frames are resized to it)',
            read_only=True),
    integer('height', 1024, 'px', 16, 8192, 'published image height', read_only=True),
    double('fps', 30.0, 'Hz', 0.1, 1000.0,
           'frame rate asked of the source; files are paced at it'),
    string('frame_id', 'camera_optical_frame', 'frame_id of the images and camera info'),
    string('calibration_file', '', "camera_info YAML or calibration file; '' = the package "
           'config', read_only=True),
    boolean('loop', True, 'start a video file again at its end'),
    double('reopen_period', 1.0, 's', 0.01, 60.0, 'wait between attempts to reopen a lost '
           'source'),
    boolean('publish_compressed', False,
            'also publish JPEG frames on /camera/image_raw/compressed'),
], config_file='weld_perception/config/camera_node.yaml')
