"""The parameter table of the weld_driver node (pure: no rclpy, nothing at import time).

The executor's settings take their defaults from plan_executor.ExecutorParams.

Hardware names (ports, baud rate, servo model, arm file) and what the bus process is started
with are read-only. config/weld_driver.yaml is tested to hold these defaults.
"""

import dataclasses

from weld_node.parameters import ParameterTable, boolean, double, integer, string
from weld_node.run_id import RUN_ID

from weld_driver.plan_correction import TrackingLimits
from weld_driver.plan_executor import ExecutorParams

#: The executor's settings take their defaults from ExecutorParams (written once, there).
_EXECUTOR = {f.name: f.default for f in dataclasses.fields(ExecutorParams)}
#: The tracking limits take theirs from plan_correction.TrackingLimits.
_TRACKING = {f.name: f.default for f in dataclasses.fields(TrackingLimits)}

WELD_DRIVER = ParameterTable('weld_driver', [
    string('port', '/dev/ttyUSB0', 'serial device of the Dynamixel bus (U2D2 / USB-RS485); '
           "the software bus: its --link", read_only=True),
    integer('baud_rate', 1000000, 'bit/s', 9600, 4500000, 'bus baud rate', read_only=True),
    # 12 ms: with 2 retries the software bus may stay silent 80 ms (below watchdog_timeout) before
    # a read fails; this shared VM stalls a process for 25-60 ms now and then (measured)
    double('latency_timer_ms', 12.0, 'ms', 0.0, 32.0,
           "USB-serial adapter latency timer (reply timeout = 2 x this + 2 ms + wire); set "
           "the adapter's to match (1 on real hardware)", read_only=True),
    integer('bus_retries', 2, '1', 0, 5,
            'extra attempts after a missing or corrupt reply before a fault', read_only=True),
    string('servo_model', 'XM430-W350', 'servo model expected on every id (checked by PING)',
           read_only=True),
    string('arm_file', '', "arm description file; '' = the installed arm.yaml (servo ids, "
           'offsets, directions, limits)', read_only=True),
    string('torch_backend', 'sim', "'relay': LCUS USB relay board on torch_port; 'sim': the "
           'same relay protocol decoded in memory', read_only=True, choices=('relay', 'sim')),
    string('torch_port', '', 'serial device of the relay board (torch_backend relay), or the '
           "relay guard's pty", read_only=True),
    double('control_rate_hz', 200.0, 'Hz', 100.0, 1000.0, 'control loop rate', read_only=True),
    double('publish_rate_hz', 50.0, 'Hz', 1.0, 200.0,
           'rate of /joint_states and /weld/tcp_pose', read_only=True),
    double('following_error_limit', _EXECUTOR['following_error_limit'], 'rad', 0.001, 1.0,
           'abort (arc off) when |commanded - measured| exceeds this'),
    double('watchdog_timeout', _EXECUTOR['watchdog_timeout'], 's', 0.02, 2.0,
           "arc off and abort when the control loop misses this long; also the servos' own "
           'bus watchdog', read_only=True),
    double('preflow_time', _EXECUTOR['preflow_time'], 's', 0.0, 10.0,
           'shielding gas before the arc strikes'),
    double('postflow_time', 0.5, 's', 0.0, 30.0, 'shielding gas after the arc ends'),
    double('start_tolerance', _EXECUTOR['start_tolerance'], 'rad', 0.001, 0.5,
           'further than this from the first point, a slow approach move (arc off) comes '
           'first'),
    boolean('auto_start', _EXECUTOR['auto_start'],
            'execute the first valid plan without /weld/start (once)'),
    boolean('hold_on_fault', _EXECUTOR['hold_on_fault'],
            'after a fault hold position (true) or turn torque off (false)'),
    boolean('torque_off_on_shutdown', True, 'turn torque off on shutdown, after the arc is off '
            '(the arm then rests on its own weight)', read_only=True),
    boolean('tracking', False,
            'seam tracking: while a plan executes, correct its remaining weld path (lateral '
            'offset only, travel speed kept) to follow the newest /weld/seam_tracked of this '
            'run; false: the plan runs as planned and the topic is not subscribed',
            read_only=True),
    double('tracking_max_lateral_offset', _TRACKING['max_lateral_offset'], 'm', 0.0001, 0.05,
           'a measured seam further than this to the side of the planned path ends the weld '
           '(arc off first)'),
    double('tracking_max_correction_rate', _TRACKING['max_correction_rate'], 'm/s', 1e-05,
           0.05, 'fastest change of the applied lateral offset (plan time)'),
    double('tracking_max_correction_accel', _TRACKING['max_correction_accel'], 'm/s^2',
           0.0001, 1.0, 'largest acceleration of the applied lateral offset: the smoothness '
           '(jerk) limit of the corrections'),
    double('tracking_max_lost_distance', _TRACKING['max_lost_distance'], 'm', 0.001, 0.5,
           'weld travel without a found tracked seam (flash frames, torch in the way) after '
           'which the weld ends (arc off first)'),
    RUN_ID,
], config_file='weld_driver/config/weld_driver.yaml')
