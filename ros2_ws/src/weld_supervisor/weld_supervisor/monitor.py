"""The monitor node of a run (`weld_stack_monitor`): subscribes to the stack's topics into the
Records, publishes the e-stop and asks the driver to start.

It lives in the entry script's process, in the user's ROS domain, so what it sees is what
`ros2 topic echo` sees.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from weld_msgs import qos
from weld_msgs.msg import ExecutionState, SeamPath, TorchState, TrackingCorrection, WeldTrajectory

from weld_supervisor.records import Records

START_RETRY_S = 3.0    # [s] a start request not answered by then is sent again


def _history(profile: QoSProfile, depth: int) -> QoSProfile:
    """The same reliability and durability as the publisher's profile, with a deeper queue, so
    no state transition is lost between two looks."""
    return QoSProfile(depth=depth, reliability=profile.reliability,
                      durability=profile.durability)


class Monitor(Node):
    """Subscribes to the stack's topics and records them; offers e-stop and start."""

    def __init__(self, records: Records, tracking: bool = False, **node_kwargs):
        super().__init__('weld_stack_monitor', **node_kwargs)
        self.records = records
        deep = _history(qos.LATCHED, 100)
        self.create_subscription(SeamPath, qos.SEAM_PATH, records.add_seam, deep)
        self.create_subscription(SeamPath, qos.GROUND_TRUTH_SEAM, records.add_ground_truth,
                                 deep)
        if tracking:      # the seam measured during the weld and what the driver made of it
            self.create_subscription(SeamPath, qos.SEAM_TRACKED, records.add_tracked,
                                     _history(qos.SENSOR, 100))
            self.create_subscription(TrackingCorrection, qos.TRACKING_CORRECTION,
                                     records.add_correction, _history(qos.FEEDBACK, 500))
        # The detector draws /weld/seam_image only while someone listens; the report needs one
        # picture, so the monitor listens from the weld start until it has one.
        self._image_sub = None
        self.image_wanted = False
        self.create_subscription(WeldTrajectory, qos.TRAJECTORY, records.add_plan, deep)
        self.create_subscription(ExecutionState, qos.EXECUTION_STATE, records.add_execution,
                                 deep)
        self.create_subscription(TorchState, qos.TORCH_STATE, records.add_torch, deep)
        self.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, records.add_diagnostics,
                                 qos.qos_for(qos.DIAGNOSTICS))
        self.create_subscription(JointState, qos.JOINT_STATES, self._on_joints,
                                 _history(qos.FEEDBACK, 500))
        self.estop_pub = self.create_publisher(Bool, qos.ESTOP, qos.qos_for(qos.ESTOP))
        # The client is made when the first start is wanted, after the driver is up, and the
        # call is made from this node's executor thread. A client that exists before its server
        # was seen to have its first request answered only a minute later (Fast DDS, jazzy).
        self.start_client = None
        self._start_wanted = False
        self._start_future = None
        self._start_sent_at = 0.0
        self.start_response: Trigger.Response | None = None
        self.create_timer(0.05, self._start_tick)

    def _on_seam_image(self, msg: Image):
        with self.records.lock:
            self.records.seam_image = msg

    def _on_joints(self, msg: JointState):
        self.records.add_joints(msg.header.stamp, msg.position)

    def request_start(self):
        """Ask the driver to execute its plan; sent again until the driver answers."""
        self._start_wanted = True
        self.image_wanted = True

    def retry_start(self):
        """Ask again after a refusal (Supervisor._follow_start decides when)."""
        self._start_future = None
        self.start_response = None

    def _image_tick(self):
        have = self.records.seam_image is not None
        if self.image_wanted and not have and self._image_sub is None:
            self._image_sub = self.create_subscription(Image, qos.SEAM_IMAGE, self._on_seam_image,
                                                       qos.qos_for(qos.SEAM_IMAGE))
        elif have and self._image_sub is not None:
            self.destroy_subscription(self._image_sub)
            self._image_sub = None

    def _start_tick(self):
        self._image_tick()
        if not self._start_wanted or self.start_response is not None:
            return
        if self._start_future is not None and self._start_future.done():
            self.start_response = self._start_future.result()
            return
        if self.start_client is None:
            self.start_client = self.create_client(Trigger, qos.START_SERVICE)
        if self._start_future is None or time.monotonic() - self._start_sent_at > START_RETRY_S:
            if self.start_client.service_is_ready():
                self._start_future = self.start_client.call_async(Trigger.Request())
                self._start_sent_at = time.monotonic()

    def estop(self, on: bool):
        self.estop_pub.publish(Bool(data=on))
