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
from weld_perception.seam_tracking import TrackerConfig
from weld_perception.temporal_filter import TemporalFilter

_DETECTOR = {f.name: f.default for f in dataclasses.fields(DetectorConfig)}
_TRACKER = {f.name: f.default for f in dataclasses.fields(TrackerConfig)}
_FILTER = {name: p.default for name, p in
           inspect.signature(TemporalFilter.__init__).parameters.items()}

#: seam_detector parameters that are DetectorConfig fields of the same name.
DETECTOR_FIELDS = ('polarity', 'max_gap_px', 'min_length_frac', 'min_contrast',
                   'coarse_contrast', 'station_step_px', 'coarse_size', 'min_evidence',
                   'net_search', 'net_check', 'net_thread', 'min_net_evidence',
                   'net_rival_evidence', 'boundary_search', 'min_boundary_evidence')

#: seam_detector parameter -> TrackerConfig field (seam tracking during the weld); the
#: tracker's polarity and max_gap_px are the detector's parameters of those names.
TRACKING_FIELDS = {
    'tracking_station_spacing': 'station_spacing',
    'tracking_window': 'window',
    'tracking_lookahead': 'lookahead',
    'torch_mask_radius': 'torch_mask_radius',
    'torch_body_radius': 'torch_body_radius',
    'tracking_glare_radius': 'glare_radius',
    'tracking_flash_ratio': 'flash_ratio',
    'tracking_flash_saturation': 'flash_saturation',
    'tracking_flash_history': 'flash_history',
    'tracking_min_contrast': 'min_contrast',
    'tracking_fit_degree': 'fit_degree',
    'tracking_outlier': 'outlier',
    'tracking_temporal_frames': 'temporal_frames',
    'tracking_temporal_tolerance': 'temporal_tolerance',
    'tracking_min_stations': 'min_stations',
    'tracking_min_fraction': 'min_fraction',
}


def _t(name: str):
    """The TrackerConfig default of a tracking parameter."""
    return _TRACKER[TRACKING_FIELDS[name]]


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
    double('min_evidence', _DETECTOR['min_evidence'], '1', 0.0, 1.0,
           "a seam whose P(right) (the evidence model of config/confidence_map.yaml: the "
           "sides alike, not along the image border, no table holes on one side...) is lower "
           'is not reported; it is also the confidence published'),
    boolean('net_search', _DETECTOR['net_search'],
            'when the gap and line searches find nothing: the seam network\'s map of the '
            'joint (config/seam_net.onnx through cv2.dnn; touching plates, fillet corners, '
            'gaps below a pixel; about 35 ms more per 1280x1024 frame without a seam)'),
    boolean('net_check', _DETECTOR['net_check'],
            'the seam network checks the line the gap or line search found: a straight line '
            'its map marks no ridge along is not reported; where its map marks another line '
            "longer and more strongly (a plate edge against the table, a fillet's upright "
            'plate top edge), that line is reported when its P(right) is at least '
            'min_net_evidence, else no seam (about 30 ms more per search that finds a line; '
            'tracking a found seam runs no network)'),
    boolean('net_thread', _DETECTOR['net_thread'],
            'with net_check: the seam network runs on a thread of its own beside the gap and '
            'line searches, so that a full search takes the two side by side on two cores '
            '(the same answer; about 8 ms sooner per 1280x1024 search where a second core is '
            'free, about 12 ms more CPU)'),
    double('min_net_evidence', _DETECTOR['min_net_evidence'], '1', 0.0, 1.0,
           "a line of the seam network whose P(right) (its evidence model in "
           "config/confidence_map.yaml) is lower is not reported"),
    double('net_rival_evidence', _DETECTOR['net_rival_evidence'], '1', 0.0, 1.0,
           'nor is any line of the seam network when a second distinct one has at least this '
           "P(right) and half the first's: two lines each look like the joint (a fillet's "
           "corner and its upright plate's top edge), which one is, is not known"),
    boolean('boundary_search', _DETECTOR['boundary_search'],
            'when the gap and line searches find nothing: look for touching plates and fillet '
            'corners (a straight sharp step between two surfaces; about 90 ms more per '
            '1280x1024 frame without a seam)'),
    double('min_boundary_evidence', _DETECTOR['min_boundary_evidence'], '1', 0.0, 1.0,
           "a boundary whose P(right) is lower is not reported, nor one when a second "
           'distinct boundary reaches it'),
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
    # seam tracking during the weld (issue 14); off: the node behaves as without it
    boolean('tracking', False,
            'while /weld/execution_state is EXECUTING, measure the seam ahead of the torch in '
            'each frame and publish it on /weld/seam_tracked (no search, /weld/seam_path keeps '
            "the plan's seam); false: /weld/execution_state and /joint_states are not even "
            'subscribed', read_only=True),
    string('arm_file', '', "arm description YAML (joint names, forward kinematics of the "
           "torch); '' = $WELD_ARM_FILE or the installed arm.yaml", read_only=True),
    double('tracking_station_spacing', _t('tracking_station_spacing'), 'm', 0.0002, 0.05,
           'spacing of the measuring stations along the seam ahead of the torch'),
    double('tracking_window', _t('tracking_window'), 'm', 0.0005, 0.05,
           "half width of the search across the plan's seam (on the plate, converted to px "
           'at each station): the largest lateral move of the plates that is still found'),
    double('tracking_lookahead', _t('tracking_lookahead'), 'm', 0.0, 2.0,
           "how far ahead of the torch to measure; 0.0 = to the seam's end"),
    double('torch_mask_radius', _t('torch_mask_radius'), 'm', 0.0, 0.2,
           'no station within this distance (on the plate) of the torch tip, nor less than '
           "this far ahead of it along the seam (nozzle, arc glare)"),
    double('torch_body_radius', _t('torch_body_radius'), 'm', 0.0, 0.2,
           'no station within this distance of the plate the forearm and torch body hide '
           'from the camera (forward kinematics: tip to elbow); 0.0 = tip mask only'),
    double('tracking_glare_radius', _t('tracking_glare_radius'), 'm', 0.0, 0.5,
           'around the torch tip: arc glare, left out of the flash-frame check'),
    double('tracking_flash_ratio', _t('tracking_flash_ratio'), '1', 1.01, 10.0,
           "a frame whose median or mean grey level is this many times the last frames' "
           'median is a flash frame (rejected, counted)'),
    double('tracking_flash_saturation', _t('tracking_flash_saturation'), '1', 0.0, 1.0,
           'a frame with more than this share of saturated pixels away from the arc glare '
           "(and 3 x the last frames') is a flash frame"),
    integer('tracking_flash_history', _t('tracking_flash_history'), 'frames', 1, 1000,
            'recent frames whose brightness the flash check compares with'),
    double('tracking_min_contrast', _t('tracking_min_contrast'), '1', 0.02, 0.95,
           'while tracking: the gap darker than both plates by this fraction of their grey '
           'level'),
    integer('tracking_fit_degree', _t('tracking_fit_degree'), '1', 0, 3,
            "degree of the robust polynomial fit of the seam's lateral offset along the seam"),
    double('tracking_outlier', _t('tracking_outlier'), 'm', 1e-5, 0.01,
           'a station this far (lateral) from the fit along the seam is an outlier'),
    integer('tracking_temporal_frames', _t('tracking_temporal_frames'), 'frames', 1, 100,
            "a station's offset is checked against its median over the last frames less one "
            '(spatter lying along the gap in one frame); 1 = no check'),
    double('tracking_temporal_tolerance', _t('tracking_temporal_tolerance'), 'm', 1e-5, 0.01,
           "a station this far (lateral) from its recent frames' median is left out"),
    integer('tracking_min_stations', _t('tracking_min_stations'), '1', 2, 10000,
            'fewest measured stations for a found tracked seam'),
    double('tracking_min_fraction', _t('tracking_min_fraction'), '1', 0.0, 1.0,
           'fewest measured stations as a share of the stations tried ahead of the torch'),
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
