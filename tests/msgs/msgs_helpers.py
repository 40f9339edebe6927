"""Helpers of the msgs tests: a subprocess whose output is read without blocking."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

PEER = Path(__file__).with_name("ros_peer.py")
ROOT = Path(__file__).resolve().parents[2]


class Proc:
    """A subprocess whose stdout lines are collected by a thread (never blocks the test)."""

    def __init__(self, args: list[str], stdin: bool = False) -> None:
        self.p = subprocess.Popen(
            args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL)
        self.lines: queue.Queue[str] = queue.Queue()
        self.all: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.all.append(line)
            self.lines.put(line.rstrip("\n"))

    def wait_line(self, predicate, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no matching line within {timeout} s; got {self.all[-5:]}; "
                                     f"stderr: {self.stderr_if_done()}")
            try:
                line = self.lines.get(timeout=min(left, 0.5))
            except queue.Empty:
                if self.p.poll() is not None and self.lines.empty():
                    raise AssertionError(f"process exited {self.p.returncode}: {self.stderr_if_done()}") from None
                continue
            if predicate(line):
                return line

    def stderr_if_done(self) -> str:
        return self.p.stderr.read() if self.p.poll() is not None else "(running)"

    def stop(self) -> None:
        if self.p.stdin:
            try:
                self.p.stdin.close()
            except BrokenPipeError:
                pass
        try:
            self.p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait(timeout=15)


def peer_args(mode: str, spec) -> list[str]:
    return [sys.executable, str(PEER), mode, json.dumps(spec)]


def cli_args(*args: str) -> list[str]:
    return [sys.executable, "-m", "xr1_msgs_py", *args]
