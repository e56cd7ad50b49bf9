"""The report's arc time: relay_guard's log at the board first, the driver's torch states else
(pure: no process, no ROS graph)."""

from __future__ import annotations

import json

import pytest

from weld_supervisor.records import Records
from weld_supervisor.report import arc_on_seconds

S = 1_000_000_000    # [ns] per second
T0 = 1_800_000_000 * S


def test_the_guard_log_holds_the_opening_a_killed_driver_never_reported():
    torch = [(T0 + 1 * S, 3, True)]                      # ARC_ON, then the driver died
    relay = [(T0 + 1 * S, 2, True), (T0 + 1 * S, 1, True),
             (T0 + 4 * S, 1, False), (T0 + 4 * S, 2, False)]   # the guard opened at +4 s
    seconds, source = arc_on_seconds(torch, relay, T0)
    assert seconds == pytest.approx(3.0) and source == 'relay_guard'


def test_without_the_guard_log_a_stream_ending_with_the_arc_on_is_unknown_not_zero():
    seconds, source = arc_on_seconds([(T0 + 1 * S, 3, True)], [], T0)
    assert seconds is None and 'unknown' in source


def test_torch_states_alone_and_arcs_before_the_start_do_not_count():
    torch = [(T0 - 5 * S, 3, True), (T0 - 4 * S, 4, False),
             (T0 + 1 * S, 3, True), (T0 + 3 * S, 4, False), (T0 + 4 * S, 1, False)]
    assert arc_on_seconds(torch, [], T0) == (pytest.approx(2.0), 'torch state')
    relay = [(T0 - 5 * S, 1, True), (T0 - 4 * S, 1, False),
             (T0 + 1 * S, 1, True), (T0 + 2 * S, 1, False), (T0 + 2 * S, 1, False),
             (T0 + 5 * S, 1, True), (T0 + 5.5 * S, 1, False)]
    assert arc_on_seconds(torch, relay, T0) == (pytest.approx(1.5), 'relay_guard')


def test_the_guard_log_is_read_and_a_cut_last_line_is_skipped(tmp_path):
    path = tmp_path / 'relay_events.jsonl'
    lines = [json.dumps({'t': 1.0, 't_ns': T0 + k * S, 'relay': 1, 'on': k == 0, 'by': 'client',
                         'reason': ''}) for k in range(2)]
    path.write_text('\n'.join(lines) + '\n{"t": 3.0, "t_ns": 18')
    records = Records()
    assert records.load_relay_events(path) == 2
    assert records.relay_switches == [(T0, 1, True), (T0 + S, 1, False)]
    assert Records().load_relay_events(tmp_path / 'none.jsonl') == 0
