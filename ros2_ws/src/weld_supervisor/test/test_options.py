"""StackOptions: the entry script's command line as a value."""

from __future__ import annotations

import argparse
import pathlib

import pytest

from weld_supervisor.options import StackOptions


def test_files_the_children_open_are_absolute_and_the_report_folder_stays_as_given():
    options = StackOptions(bag=pathlib.Path('bags/x.mcap'), record='out.mcap',
                           params=pathlib.Path('p.yaml'), report=pathlib.Path('reports/demo'))
    assert options.bag == pathlib.Path.cwd() / 'bags/x.mcap'
    assert options.record == pathlib.Path.cwd() / 'out.mcap'
    assert options.params.is_absolute()
    assert options.report == pathlib.Path('reports/demo')


def test_from_namespace_names_an_option_the_options_do_not_know():
    assert StackOptions.from_namespace(argparse.Namespace(timeout=5.0)).timeout == 5.0
    with pytest.raises(TypeError, match='travel_sped'):
        StackOptions.from_namespace(argparse.Namespace(travel_sped=0.01))


def test_a_run_id_is_a_string_every_node_reads_the_same():
    from weld_supervisor.options import new_run_id, run_id_problem
    assert run_id_problem(new_run_id()) == ''
    assert run_id_problem('cell-3.run_7') == ''
    for bad in ('123', '', '-x', 'a b', 'yes', 'null', 'x' * 65):
        assert run_id_problem(bad), bad
