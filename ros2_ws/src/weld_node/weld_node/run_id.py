"""One weld, one owner: the run id that ties the plan messages of one run of the stack together.

weld_stack.py makes a run id and gives it to every node that makes or takes a plan (parameter
``run_id``, RUN_ID below). seam_detector writes it into each SeamPath, anfis_ik and the planner
pass it on into JointPath and WeldTrajectory, and anfis_ik, the planner and the driver take only
messages of their own run: a second stack, or any stray planner, in the same ROS domain cannot
feed them. A node started by hand has run_id '' and takes only messages with an empty run_id.
Pure: no rclpy.
"""

from __future__ import annotations

from typing import Callable

from weld_node.parameters import string

RUN_ID = string('run_id', '', "the run this node belongs to (weld_stack.py sets it); a plan "
                "message (SeamPath, JointPath, WeldTrajectory) of another run is ignored; '' = "
                "take only messages with an empty run_id (a node started by hand)",
                read_only=True)


class RunFilter:
    """Accepts the messages of one run; warns once per foreign run id and counts the rest.

    :param run_id: this node's run ('' = standalone)
    :param what: the messages filtered, for the warning ('SeamPath on /weld/seam_path')
    :param warn: called with the warning text (a node's logger.warning)
    """

    def __init__(self, run_id: str, what: str, warn: Callable[[str], None]):
        self.run_id = run_id
        self.what = what
        self.warn = warn
        self.ignored = 0                       # messages of another run
        self._warned: set[str] = set()

    def accept(self, message_run_id: str) -> bool:
        """True for a message of this node's run; False (warned once, counted) otherwise."""
        if message_run_id == self.run_id:
            return True
        self.ignored += 1
        if message_run_id not in self._warned:
            self._warned.add(message_run_id)
            self.warn(f'ignoring {self.what} of run {message_run_id!r}: this node belongs to '
                      f'run {self.run_id!r} (another stack or node in this ROS domain?)')
        return False
