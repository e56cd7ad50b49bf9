"""weld_msgs.set_points: the wire feed speed and voltage a WeldTrajectory may carry."""

import math

import pytest

from weld_msgs.set_points import VOLTAGE_RANGE, WIRE_FEED_SPEED_RANGE, set_point_problem


def test_the_ranges_and_their_ends_are_weldable():
    for wfs in WIRE_FEED_SPEED_RANGE:
        for volts in VOLTAGE_RANGE:
            assert set_point_problem(wfs, volts) == ''


@pytest.mark.parametrize('wfs, volts, words', [
    (0.0, 18.0, 'wire_feed_speed 0.0 m/s is outside'),
    (math.nan, 18.0, 'wire_feed_speed nan'),
    (0.08, 9.0, 'voltage 9.0 V is outside'),
    (0.08, math.inf, 'voltage inf V'),
])
def test_a_bad_set_point_is_named_with_its_value_and_range(wfs, volts, words):
    assert words in set_point_problem(wfs, volts)
