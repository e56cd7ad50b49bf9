"""What a run of the stack is asked to do: the entry script's command line as a typed value.

weld_stack.py parses its options into an argparse namespace and turns it into StackOptions;
benchmarks and tests build StackOptions directly. The files the children read or write are
made absolute, so a child started in another folder finds the same files (the report folder is
written by the entry script itself and stays as given).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import re
import time


@dataclasses.dataclass
class StackOptions:
    """Every option of weld_stack.py (see its --help for the meaning of each)."""

    bag: pathlib.Path | None = None         # replay this bag as the camera
    camera: str | None = None               # or a live camera / video file (OpenCV source)
    scenario: pathlib.Path | None = None    # or the live simulated camera on this scenario
    tracking: bool = False                  # correct the running plan by the seam seen now
    sim: bool = True                        # software servo bus and simulated welder
    hardware: bool = False                  # real servos and torch relay board
    port: str | None = None                 # servo bus serial port (--hardware)
    torch_port: str | None = None           # torch relay board serial port (--hardware)
    params: pathlib.Path | None = None      # user parameter YAML for every node
    only: list[str] | None = None           # start only these nodes here
    record: pathlib.Path | None = None      # record every topic to this MCAP file
    overwrite: bool = False                 # --record may replace an existing file
    report: pathlib.Path | None = None      # report folder (summary.json, report.png)
    travel_speed: float | None = None       # [m/s] torch travel speed; None: planner config
    start: str = 'auto'                     # 'auto' or 'operator'
    stable_frames: int = 5                  # frames combined before an auto start
    timeout: float = 120.0                  # [s] give up on a weld not finished by then
    up_timeout: float = 30.0                # [s] wait this long for every node to come up
    status_period: float = 1.0              # [s] status line period when not on a tty
    run_id: str = ''                        # the run's id, given to every plan node ('' none)

    def __post_init__(self):
        for name in ('bag', 'scenario', 'params', 'record'):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, pathlib.Path(value).absolute())

    @classmethod
    def from_namespace(cls, args: argparse.Namespace) -> StackOptions:
        """The options of a parsed command line; an option this class does not know is a
        programming error, named."""
        known = {field.name for field in dataclasses.fields(cls)}
        unknown = set(vars(args)) - known
        if unknown:
            raise TypeError(f'options {", ".join(sorted(unknown))} are parsed by the entry '
                            'script but not fields of weld_supervisor.options.StackOptions')
        return cls(**vars(args))


RUN_ID_PATTERN = re.compile(r'[A-Za-z][A-Za-z0-9_.-]{0,63}')


def new_run_id() -> str:
    """A run id for this run: run-<UTC time>-<pid>, a string that no YAML reads as a number."""
    return f"run-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{os.getpid()}"


def run_id_problem(run_id: str) -> str:
    """Why run_id cannot be a run id ('' when it can): a letter first, then letters, digits,
    '_', '.', '-', at most 64, and no word YAML reads as something else (yes, null), so
    `-p run_id:=...` passes it as the same string."""
    import yaml
    if RUN_ID_PATTERN.fullmatch(run_id) and yaml.safe_load(run_id) == run_id:
        return ''
    return (f'--run-id {run_id!r}: expected a letter, then up to 63 letters, digits, '
            "'_', '.' or '-'")
