"""Child processes of the demo, eval, benches and tests: start with a log, tail, stop; and the
children stop when their parent does.

Two guards, since a parent can end in two ways:
- stopped by a signal it can handle (Ctrl-C, SIGTERM from a job runner): `exit_on_signals()`
  turns SIGTERM and SIGHUP into SystemExit, so `finally` blocks and `with Children()` stop
  every child (SIGINT first, then SIGKILL) as after Ctrl-C;
- killed outright (SIGKILL, a crash): each child is started under util-linux `setpriv
  --pdeathsig TERM`, so the kernel sends it SIGTERM when the thread that started it dies.
  Start children from a long-lived thread (the main one): the signal follows that thread.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    """A TCP port free on localhost now, for a child to listen on (a viewer, a browser)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def with_ros_params(args: list[str], **params: object) -> list[str]:
    """`args` with `-p name:=value` for each param, inside its `--ros-args` section (added when
    absent), so they reach the node's parameters whatever other ROS arguments it has."""
    ps = [x for k, v in params.items() for x in ("-p", f"{k}:={v}")]
    return [*args, *ps] if "--ros-args" in args else [*args, "--ros-args", *ps]


def _with_parent_death_signal(args: list[str]) -> list[str]:
    """Prefix util-linux's setpriv (it sets PR_SET_PDEATHSIG, then execs: same pid), where it
    exists. Not preexec_fn: that is unsafe in a process with threads (rclpy spins in one)."""
    setpriv = shutil.which("setpriv")
    return [setpriv, "--pdeathsig", "TERM", "--", *args] if setpriv else list(args)


class Child:
    """One subprocess, its output in `<log_dir>/<name>.log`."""

    def __init__(self, name: str, args: list[str], log_dir: Path,
                 env: dict[str, str] | None = None, cwd: Path = ROOT) -> None:
        self.name = name
        self.args = list(args)
        self.log_path = Path(log_dir) / f"{name}.log"
        self._log = open(self.log_path, "w")  # noqa: SIM115 - open as long as the process
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.p = subprocess.Popen(_with_parent_death_signal(self.args), cwd=cwd,
                                  stdout=self._log, stderr=subprocess.STDOUT, env=env)

    @property
    def pid(self) -> int:
        return self.p.pid

    def alive(self) -> bool:
        return self.p.poll() is None

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def tail(self, n: int = 3000) -> str:
        try:
            return self.log()[-n:]
        except OSError:
            return ""

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Ask it to stop (SIGINT: a ROS node shuts down cleanly), kill it after `timeout`."""
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(timeout=10)
        self._log.close()
        return self.p.returncode


class Children:
    """The children of one run; `with Children(log_dir) as kids:` stops them all at the end,
    the last started first (the node before the bridge it talks to)."""

    def __init__(self, log_dir: Path, env: dict[str, str] | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = env
        self.started: list[Child] = []

    def start(self, name: str, args: list[str]) -> Child:
        child = Child(name, args, self.log_dir, self.env)
        self.started.append(child)
        return child

    def check_alive(self, waiting_for: str) -> None:
        """Raise RuntimeError with the log tail of any child that has exited."""
        for c in self.started:
            if not c.alive():
                raise RuntimeError(f"{c.name} exited (code {c.p.returncode}) while waiting "
                                   f"for {waiting_for}:\n{c.tail()}")

    def stop_all(self) -> None:
        while self.started:
            self.started.pop().stop()

    def __enter__(self) -> Children:
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()


def exit_on_signals() -> None:
    """SIGTERM and SIGHUP raise SystemExit in the main thread (as SIGINT raises
    KeyboardInterrupt), so cleanup code runs and children are stopped."""
    def leave(signum, _frame):
        raise SystemExit(128 + signum)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, leave)


class SpinningNode:
    """An rclpy node in a context of its own, spun by a daemon thread: the listening half of
    the demo, the evaluation, the benches and the tests. Make subscriptions and publishers on
    `.node`, then `start()`. A DDS participant carries one type per topic, so a listener of
    another type than the graph's for the same topic needs a SpinningNode of its own."""

    def __init__(self, name: str, namespace: str | None = None) -> None:
        import threading

        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node(name, namespace=namespace, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)

    def start(self) -> SpinningNode:
        self.thread.start()
        return self

    def _spin(self) -> None:
        while self.ctx.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - the context shut down under us at close
                return

    def close(self) -> None:
        # The executor first: a daemon thread still inside spin_once when the interpreter
        # exits aborts the process ("terminate called without an active exception").
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()
        if self.thread.is_alive():
            self.thread.join(timeout=5)
