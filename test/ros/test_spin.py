"""The teardown watchdog of every node's main(): a stop signal always stops the process."""

import subprocess
import sys
import time

HANGING_TEARDOWN = """
import time
import edf_ros.ros.spin as spin
spin.TEARDOWN_TIMEOUT_S = 0.5
with spin.bounded_teardown("stuck_node"):
    time.sleep(60)  # a teardown that never returns
"""

QUICK_TEARDOWN = """
import time
import edf_ros.ros.spin as spin
spin.TEARDOWN_TIMEOUT_S = 0.5
with spin.bounded_teardown("quick_node"):
    pass
time.sleep(1.5)
print("still here")
"""


def run(code: str) -> tuple[subprocess.CompletedProcess, float]:
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    return done, time.monotonic() - start


def test_a_hanging_teardown_is_cut_with_the_stacks_dumped():
    done, seconds = run(HANGING_TEARDOWN)
    assert done.returncode == 0, done.stderr
    assert seconds < 30
    assert "stuck_node: teardown did not finish" in done.stderr
    assert 'File "<string>", line 6' in done.stderr  # the stack dump, at the sleep


def test_a_finished_teardown_disarms_the_watchdog():
    done, _ = run(QUICK_TEARDOWN)
    assert done.returncode == 0, done.stderr
    assert "still here" in done.stdout and "teardown did not finish" not in done.stderr
