"""Node processes: what one process of the graph is, its command line (the package's config,
then the user's parameter file, then the run's overrides), starting it with its output in a log
file, watching it and stopping it."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import signal
import subprocess
import sys
import time

from weld_node.parent_watch import PARENT_PID_ENV

from weld_supervisor.errors import StackError


@dataclasses.dataclass
class NodeSpec:
    """One process of the graph."""

    name: str                 # as in --only, and the log file's name
    package: str
    executable: str
    args: list[str]
    ros_node: str = ''        # node name in the ROS graph, when it is a ROS node ('' = none)
    params: bool = True       # takes --ros-args --params-file <package config>
    nice: int = 0             # niceness added at start (> 0: yields the cores to the others)
    env: dict = dataclasses.field(default_factory=dict)   # variables added to its environment

    def link(self) -> pathlib.Path | None:
        """The device link a simulator makes (its --link argument), or None."""
        if '--link' in self.args:
            return pathlib.Path(self.args[self.args.index('--link') + 1])
        return None


def executable_path(package: str, executable: str) -> pathlib.Path:
    """The installed executable of a package (as `ros2 run` finds it)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = pathlib.Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise StackError(f'package {package} is not installed; run make setup') from None
    path = prefix / 'lib' / package / executable
    if not path.exists():
        raise StackError(f'{package}/{executable} is not installed ({path}); run make setup')
    return path


def package_config(package: str, executable: str) -> pathlib.Path | None:
    """The package's parameter defaults for this executable (config/<executable>.yaml)."""
    from ament_index_python.packages import get_package_share_directory
    path = pathlib.Path(get_package_share_directory(package)) / 'config' / f'{executable}.yaml'
    return path if path.is_file() else None


def node_command(spec: NodeSpec, user_params: pathlib.Path | None,
                 overrides: dict[str, str]) -> list[str]:
    """The command line of one node: its defaults, the user's YAML over them, then overrides."""
    cmd = [sys.executable, str(executable_path(spec.package, spec.executable)), *spec.args]
    if spec.ros_node:
        ros = ['--ros-args', '-r', f'__node:={spec.ros_node}']
        config = package_config(spec.package, spec.executable) if spec.params else None
        if config is not None:
            ros += ['--params-file', str(config)]
        if user_params:
            ros += ['--params-file', str(user_params)]
        for key, value in overrides.items():
            ros += ['-p', f'{key}:={value}']
        cmd += ros
    return cmd


def ending_with_this_process(cmd: list[str]) -> tuple[list[str], dict[str, str]]:
    """cmd started so that it ends when this process dies, whatever kills it, and the
    environment that names this process as its parent (weld_node.parent_watch).

    The child runs through weld_supervisor.end_with_parent (PR_SET_PDEATHSIG: SIGTERM, then
    exec, same pid). The kernel sends the signal when the *thread* that started the child
    ends, so children are started from the main thread, which lives as long as the process.
    """
    pid = str(os.getpid())
    wrapped = [sys.executable, '-m', 'weld_supervisor.end_with_parent', pid, *cmd]
    return wrapped, dict(os.environ, **{PARENT_PID_ENV: pid})


class NodeProcess:
    """A started node process that ends with this one; its output goes to
    <log_dir>/<name>.log."""

    def __init__(self, spec: NodeSpec, cmd: list[str], log_dir: pathlib.Path,
                 cwd: pathlib.Path | None = None):
        self.spec = spec
        self.log_path = log_dir / f'{spec.name}.log'
        self._log = open(self.log_path, 'wb')
        self._interrupted = False
        wrapped, env = ending_with_this_process(cmd)
        env.update(spec.env)
        # A session of its own: Ctrl-C reaches only the entry script, which stops the children
        # in a safe order (driver first, so the arc goes off before anything else stops). A
        # killed entry script cannot do that: then the kernel's SIGTERM ends every child.
        self.popen = subprocess.Popen(wrapped, stdout=self._log, stderr=subprocess.STDOUT,
                                      start_new_session=True, cwd=cwd, env=env)
        if spec.nice > 0:       # before the child's interpreter starts any thread (inherited)
            try:
                os.setpriority(os.PRIO_PROCESS, self.popen.pid,
                               min(os.getpriority(os.PRIO_PROCESS, 0) + spec.nice, 19))
            except OSError:     # it already ended: its exit code says why
                pass

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def tail(self, lines: int = 15) -> str:
        """The last lines of its log, indented for an error message."""
        self._log.flush()
        text = self.log_path.read_text(errors='replace').splitlines()
        return '\n'.join('    ' + line for line in text[-lines:])

    def wait_for_link(self, timeout: float = 10.0) -> bool:
        """Wait until the device link of a simulator exists; True at once for other nodes."""
        link = self.spec.link()
        if link is None:
            return True
        deadline = time.monotonic() + timeout
        while not link.exists() and self.alive() and time.monotonic() < deadline:
            time.sleep(0.02)
        return link.exists()

    def interrupt(self) -> None:
        """SIGINT, once, without waiting (stop() then waits; it sends no second SIGINT, which
        would interrupt the child's own shutdown)."""
        if self.popen.poll() is None and not self._interrupted:
            self.popen.send_signal(signal.SIGINT)
            self._interrupted = True

    def stop(self, timeout: float) -> int | None:
        """SIGINT, then SIGTERM after timeout [s], then SIGKILL to its group; the exit code."""
        if self.popen.poll() is None:
            self.interrupt()
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.send_signal(signal.SIGTERM)
                try:
                    self.popen.wait(3.0)
                except subprocess.TimeoutExpired:
                    os.killpg(self.popen.pid, signal.SIGKILL)
                    self.popen.wait(3.0)
        self._log.close()
        return self.popen.returncode
