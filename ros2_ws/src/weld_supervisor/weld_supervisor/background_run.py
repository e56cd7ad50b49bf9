"""The entry script run in the background, as the fault tests and bench/faults.py watch it: its
output in a log file, its run folder, the pids of the nodes it started, its simulated welder;
close() leaves no process of the run behind."""

from __future__ import annotations

import os
import pathlib
import re
import signal
import subprocess
import sys

from weld_supervisor.process_tree import running


class BackgroundRun:
    """``python weld_stack.py ARGS...`` started now, its output going to ``log``.

    :param script: the entry script (its folder is the working directory)
    :param env: variables added to this process's environment
    """

    def __init__(self, script: pathlib.Path, log: pathlib.Path, *args, env: dict | None = None):
        self.log = pathlib.Path(log)
        self._out = open(self.log, 'w')
        self.popen = subprocess.Popen([sys.executable, str(script), *map(str, args)],
                                      stdout=self._out, stderr=subprocess.STDOUT,
                                      cwd=pathlib.Path(script).parent,
                                      env=dict(os.environ, **(env or {})))

    def output(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.log.read_text(errors='replace')

    def run_folder(self, required: bool = True) -> pathlib.Path | None:
        """The run folder the entry script printed; None (or, when required, an error with
        the output so far) before it has printed one."""
        match = re.search(r'run folder (\S+)', self.output())
        if match is None and required:
            raise RuntimeError(f'no run folder printed yet:\n{self.output()[-3000:]}')
        return pathlib.Path(match.group(1)) if match else None

    def pids(self) -> dict[str, int]:
        """Node name -> pid of every process the entry script says it started."""
        return {name: int(pid) for name, pid in
                re.findall(r'started (\S+) \(pid (\d+)\)', self.output())}

    def welder(self, **request) -> dict | None:
        """The simulated welder's answer on its control socket; None without one (yet)."""
        from weld_sim.sim_control import request as send
        run = self.run_folder(required=False)
        if run is None:
            return None
        try:
            return send(run / 'welder.sock', timeout=2.0, **request)
        except (OSError, ValueError):
            return None

    def arc_on(self) -> bool:
        state = self.welder(op='state')
        return bool(state and state['arc_on'])

    def wait(self, timeout: float) -> int:
        """The exit code within timeout [s]; the entry script is killed if it has not ended
        (the nodes it left, if any, are left for the caller to find)."""
        try:
            return self.popen.wait(timeout)
        finally:
            if self.popen.poll() is None:
                self.popen.kill()
                self.popen.wait(10.0)
            self._out.close()

    def close(self, grace: float = 0.0) -> None:
        """Stop the entry script (SIGINT and up to grace [s] for its clean shutdown, then
        SIGKILL) and kill every process group it started that still runs."""
        if self.popen.poll() is None and grace > 0:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(grace)
            except subprocess.TimeoutExpired:
                pass
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait(10.0)
        for pid in self.pids().values():
            if running(pid):
                try:
                    os.killpg(pid, signal.SIGKILL)
                except OSError:
                    pass
        if not self._out.closed:
            self._out.close()
