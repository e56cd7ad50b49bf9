"""The welding set-points a WeldTrajectory may carry: one rule for the planner and the driver.

Pure; installed as ``weld_msgs.set_points`` beside the message types whose fields it bounds, so
the driver does not import the planning package for it.

The planner writes wire feed speed [m/s] and arc voltage [V] into every WeldTrajectory and the
driver refuses a plan whose set-points are outside these ranges, so both use this module: the
planner's parameter table takes its ranges from here and plan_weld checks each plan with
set_point_problem, the driver's torch with the same function. A plan the planner publishes is
then never one the driver refuses for its set-points.
"""

from __future__ import annotations

import math

#: [m/s] wire feed speed: 0.6 m/min .. 30 m/min (above any MIG wire feeder; 0 = no wire, no arc).
WIRE_FEED_SPEED_RANGE = (0.01, 0.5)
#: [V] arc voltage: a MIG arc needs at least about 10 V; 50 V is above any MIG process.
VOLTAGE_RANGE = (10.0, 50.0)


def set_point_problem(wire_feed_speed: float, voltage: float) -> str:
    """'' when the set-points are weldable, else which one is not and why (value and range).

    :param wire_feed_speed: [m/s]
    :param voltage: [V]
    """
    low, high = WIRE_FEED_SPEED_RANGE
    if not (math.isfinite(wire_feed_speed) and low <= wire_feed_speed <= high):
        return (f'wire_feed_speed {wire_feed_speed} m/s is outside {low}..{high} m/s (the '
                'driver would refuse the plan)')
    low, high = VOLTAGE_RANGE
    if not (math.isfinite(voltage) and low <= voltage <= high):
        return f'voltage {voltage} V is outside {low}..{high} V (the driver would refuse the plan)'
    return ''
