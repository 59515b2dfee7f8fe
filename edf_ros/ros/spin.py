"""The one ``main()`` body of every edf_ros node: start, spin, stop cleanly on a signal."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from edf_ros.config import ConfigError
from edf_ros.policy import PolicyError

__all__ = ["run_node"]

# What a node constructor raises for bad parameters or files: reported, exit code 1.
START_ERRORS = (ConfigError, PolicyError, ValueError, OSError)

# Middleware teardown after a stop signal has, rarely, not returned (a DDS participant
# waiting on a peer); past this the threads' stacks are dumped and the process exits.
TEARDOWN_TIMEOUT_S = 8.0

# The spin loop looks at the stop flag this often (a running callback delays it more).
STOP_POLL_S = 0.2


def run_node(
    make_node: Callable[[], Node],
    name: str,
    make_executor: Callable[[Node], Executor] | None = None,
    args: list[str] | None = None,
) -> int:
    """Build the node, spin it until SIGINT/SIGTERM, and shut down; the process's exit code.

    The signals are this loop's own, not rclpy's: with rclpy's handlers a fresh-clone CI
    run saw a node ignore SIGTERM for 15 s, idle, without its spin ever returning (so the
    teardown watchdog was never armed). Here a signal only sets a flag, and the loop
    spins in short slices and stops when it sees it.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    previous = {
        number: signal.signal(number, lambda *_: stop.set())
        for number in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        node = make_node()
    except START_ERRORS as error:
        print(f"{name}: cannot start: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = make_executor(node) if make_executor else SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=STOP_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        with bounded_teardown(name):
            executor.shutdown(timeout_sec=5.0)  # do not wait forever on a running inference
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


@contextmanager
def bounded_teardown(name: str) -> Iterator[None]:
    """Bound the teardown inside the block: a stop signal must stop the process.

    faulthandler's own thread dumps every stack (it needs no GIL, so it works even if a
    C call holds it); the timer, a moment later, says so and exits with 0, because the
    node's own work has stopped by then and only the middleware is still closing.
    """
    faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT_S, exit=False)

    def give_up() -> None:
        print(
            f"{name}: teardown did not finish in {TEARDOWN_TIMEOUT_S:.0f} s "
            "(stacks above); exiting",
            file=sys.stderr,
            flush=True,
        )
        os._exit(0)

    timer = threading.Timer(TEARDOWN_TIMEOUT_S + 0.5, give_up)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        faulthandler.cancel_dump_traceback_later()
