"""Start, wait for and stop real node processes (launch_testing is not on PyPI).

Children inherit the test run's environment, which the root conftest keeps on
loopback DDS with a domain id of its own.
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

TEST_DIR = Path(__file__).parent


class NodeProcess:
    """A child process whose combined output is read line by line in the background."""

    def __init__(self, args: list[str], name: str, env: dict[str, str]):
        self.name = name
        self.lines: list[str] = []
        self._changed = threading.Condition()
        self.process = subprocess.Popen(
            args,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            env={**os.environ, **env, "PYTHONUNBUFFERED": "1"},
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stdout:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout: float = 30.0) -> re.Match:
        """Block until a line matches ``pattern``; fail with the output on timeout or exit."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        seen = 0
        with self._changed:
            while True:
                for line in self.lines[seen:]:
                    if match := regex.search(line):
                        return match
                seen = len(self.lines)
                if self.process.poll() is not None and not self._reader_pending():
                    pytest.fail(
                        f"{self.name} exited ({self.process.returncode}) before "
                        f"printing /{pattern}/:\n{self.output}"
                    )
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    pytest.fail(f"{self.name}: no /{pattern}/ within {timeout} s:\n{self.output}")
                self._changed.wait(min(remaining, 0.2))

    def _reader_pending(self) -> bool:
        return not self.process.stdout.closed and self.process.poll() is None

    def wait(self, timeout: float = 60.0) -> int:
        return self.process.wait(timeout=timeout)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` and wait; kill (and fail) if the process does not exit in time."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
                pytest.fail(f"{self.name} ignored signal {sig} for {timeout} s:\n{self.output}")
        return self.process.returncode


_domains = itertools.count()


@pytest.fixture
def start_process():
    """Factory: ``start_process(args, name)`` -> NodeProcess; all are stopped at teardown.

    Each test gets a DDS domain of its own: participants of an earlier test's
    processes, still being cleaned up, then cannot match this test's nodes.
    """
    started: list[NodeProcess] = []
    base = int(os.environ.get("ROS_DOMAIN_ID", "1"))
    domain = {"ROS_DOMAIN_ID": str((base + next(_domains)) % 100 + 1)}

    def start(args: list[str], name: str | None = None) -> NodeProcess:
        process = NodeProcess(args, name or Path(args[0]).name, domain)
        started.append(process)
        return process

    yield start
    for process in started:
        if process.process.poll() is None:
            process.process.kill()
            process.process.wait()
        # pytest shows this only for a failed test: every process's side of the story
        print(f"--- {process.name} (exit {process.process.returncode}) ---\n{process.output}")


def python_script(name: str) -> list[str]:
    """Command line running a helper script of this folder with the test's interpreter."""
    return [sys.executable, str(TEST_DIR / name)]


@pytest.fixture
def script_command():
    """``script_command(name)`` -> argv that runs a helper script of test/ros/."""
    return python_script
