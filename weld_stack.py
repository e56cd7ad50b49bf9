#!/usr/bin/env python3
"""Run the weld stack: start every node as its own process, watch them, weld, report.

  make run                                   the built-in demo: replay a bundled bag, weld its
                                             seam on the software servo bus and simulated welder,
                                             print a summary and write a report
  tools/env.sh python weld_stack.py --bag FILE [--record OUT.mcap]
  tools/env.sh python weld_stack.py --scenario drift_3mm_gap [--tracking off]
                                             the live simulated camera: plates that drift while
                                             they are welded, the seam tracked and the plan
                                             corrected on the way
  tools/env.sh python weld_stack.py --camera /dev/video0 --hardware --port /dev/ttyUSB0 \\
      --torch-port /dev/ttyUSB1               a real cell: never welds without /weld/start
  tools/env.sh python weld_stack.py --only seam_detector,anfis_ik   part of the graph here

Exit codes: 0 weld done (or a run stopped cleanly), 1 a node process died, 2 refused to start
(bad argument, calibration or model file that does not match, a --report or --record path that
cannot be written or would overwrite data, weld nodes of another stack already in the ROS
domain), 3 weld aborted (fault, e-stop, or the driver refused the start), 4 no finished weld
in --timeout (with why no plan came, e.g. a seam below anfis_ik's min_confidence), 130
interrupted (Ctrl-C / SIGTERM), after a clean shutdown in every case: arc off first, then
motion, then the other nodes. Operator-started runs (--hardware) end with their weld the same
way. Every node ends when this script dies, whatever kills it (the kernel sends
it SIGTERM).
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile

# The options and main() only; the machinery (process graph, node processes, pre-flight checks,
# monitor node, supervisor and exit codes, report) is the weld_supervisor package.
ROOT = pathlib.Path(__file__).resolve().parent
DEFAULT_BAG = ROOT / 'bags' / 'oblique.mcap'
DEFAULT_REPORT = ROOT / 'reports' / 'demo'
SCENARIOS = ROOT / 'ros2_ws' / 'src' / 'weld_sim' / 'config' / 'scenarios'


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='weld_stack.py', description=__doc__.split('\n\n')[0],
        epilog=__doc__.split('\n\n', 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--bag', type=pathlib.Path, default=None,
                        help=f'replay this MCAP bag as the camera (default {DEFAULT_BAG.name})')
    source.add_argument('--camera', metavar='DEVICE',
                        help='a live camera: /dev/videoN or anything OpenCV opens')
    source.add_argument('--scenario', type=pathlib.Path, metavar='FILE',
                        help='the live simulated camera (weld_sim camera_sim) on this scenario '
                             'file: plates that may move while they are welded, the torch, '
                             'arc glare and flash in view (shipped: '
                             f'{", ".join(sorted(p.stem for p in SCENARIOS.glob("*.yaml")))} '
                             f'in {SCENARIOS.relative_to(ROOT)}; a bare name picks one)')
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--sim', action='store_true', default=True,
                      help='software servo bus and simulated welder (default)')
    mode.add_argument('--hardware', action='store_true',
                      help='real servos and torch; a weld starts only on /weld/start')
    parser.add_argument('--port', help='servo bus serial port in --hardware mode')
    parser.add_argument('--torch-port', help='torch relay board serial port in --hardware mode')
    parser.add_argument('--params', type=pathlib.Path,
                        help='a ROS parameter YAML passed to every node after its defaults')
    parser.add_argument('--only', type=lambda s: [x for x in s.split(',') if x],
                        help='start only these nodes here (comma-separated); the rest run '
                             'elsewhere in the same ROS domain')
    parser.add_argument('--record', type=pathlib.Path, metavar='FILE',
                        help='record every topic of the run to this rosbag2-layout MCAP file '
                             '(never the bag being played; an existing file only with '
                             '--overwrite)')
    parser.add_argument('--overwrite', action='store_true',
                        help='let --record replace an existing file')
    parser.add_argument('--report', type=pathlib.Path, default=DEFAULT_REPORT, metavar='DIR',
                        help='where the weld report (summary.json, report.png) goes '
                             f'(default {DEFAULT_REPORT.relative_to(ROOT)})')
    parser.add_argument('--tracking', choices=('on', 'off'), default=None,
                        help="'on': during the weld the detector measures the seam ahead of "
                             'the torch and the driver corrects the rest of the plan by it '
                             "(default with --scenario); 'off': the plan made before the arc "
                             'struck is executed as it is (default otherwise)')
    parser.add_argument('--travel-speed', type=float, metavar='M_PER_S',
                        help='torch travel speed along the seam [m/s] (default: planner config)')
    parser.add_argument('--start', choices=('auto', 'operator'), default=None,
                        help="'auto': start the weld once the seam is stable (the sim default); "
                             "'operator': wait for /weld/start (always so with --hardware)")
    parser.add_argument('--stable-frames', type=int, default=5, metavar='N',
                        help='frames the seam filter must have combined before an auto start')
    parser.add_argument('--timeout', type=float, default=120.0, metavar='S',
                        help='give up on a weld that has not finished after this long [s]')
    parser.add_argument('--up-timeout', type=float, default=30.0, metavar='S',
                        help='how long to wait for every node to come up [s]')
    parser.add_argument('--status-period', type=float, default=1.0, metavar='S',
                        help='how often the live status line is printed when not on a tty [s]')
    parser.add_argument('--run-id', metavar='ID', default='',
                        help='the id of this run, given to every node that makes or takes a '
                             'plan (they take only their own run\'s); default: a new one. '
                             'Give both machines of a split (--only) run the same id')
    args = parser.parse_args(argv)
    if args.hardware:
        args.sim = False
        if args.start == 'auto':
            parser.error('--start auto is refused with --hardware: an operator starts a weld')
        args.start = 'operator'
    elif args.start is None:
        args.start = 'auto'
    if args.scenario is not None and not args.scenario.suffix \
            and not args.scenario.exists() and len(args.scenario.parts) == 1:
        args.scenario = SCENARIOS / f'{args.scenario}.yaml'     # a shipped scenario by name
    if not args.camera and args.scenario is None and args.bag is None:
        args.bag = DEFAULT_BAG
    if args.tracking is None:
        args.tracking = 'on' if args.scenario is not None else 'off'
    args.tracking = args.tracking == 'on'
    if args.travel_speed is not None and not 0.0 < args.travel_speed <= 0.1:
        parser.error(f'--travel-speed {args.travel_speed}: must be in (0, 0.1] m/s')
    if args.stable_frames < 1:
        parser.error(f'--stable-frames {args.stable_frames}: must be at least 1')
    from weld_supervisor.options import new_run_id, run_id_problem
    if args.run_id and run_id_problem(args.run_id):
        parser.error(run_id_problem(args.run_id))
    args.run_id = args.run_id or new_run_id()
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    from weld_supervisor.errors import StackError
    from weld_supervisor.graph import build_graph
    from weld_supervisor.options import StackOptions
    from weld_supervisor.preflight import preflight
    from weld_supervisor.processes import node_command
    from weld_supervisor.supervisor import EXIT_REFUSED, Supervisor
    options = StackOptions.from_namespace(args)
    try:
        preflight(options, bundled_bags=ROOT / 'bags')
        run_dir = pathlib.Path(tempfile.mkdtemp(prefix='weld_stack_'))
        graph = build_graph(options, run_dir)
        commands = [(spec, node_command(spec, options.params, ov)) for spec, ov in graph]
    except StackError as exc:
        print(f'weld_stack: refused to start: {exc}', file=sys.stderr)
        return EXIT_REFUSED
    except Exception as exc:  # a model or calibration file that does not match, named in exc
        print(f'weld_stack: refused to start: {type(exc).__name__}: {exc}', file=sys.stderr)
        return EXIT_REFUSED
    return Supervisor(options, commands, run_dir, cwd=ROOT).run()


if __name__ == '__main__':
    sys.exit(main())
