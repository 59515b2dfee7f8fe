"""infer_node as a real process: start-up until its service is advertised, peak RSS, and
the ROS overhead of a SamplePoses round trip (round trip minus the node's inference time).

Imported only when the ROS measurements run. This module does not import rclpy; the
node and the client (:mod:`edf_ros.ros.bench_client`) are child processes, each on
loopback discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in a domain of the
bench's own.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

from edf_ros.bench.stats import summarize
from edf_ros.geometry import PointCloud
from edf_ros.paths import config_path

__all__ = ["measure_infer_node", "measure_node_startup", "ros_environment"]


def ros_environment(domain_id: int) -> dict[str, str]:
    """The environment of every child that starts rclpy: loopback only, own domain."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; conflicts with the range setting
    return env


class _Child:
    """A child process whose output lines are kept with their arrival times."""

    def __init__(self, args: list[str], env: dict[str, str]):
        self.lines: list[tuple[float, str]] = []
        self.started = time.monotonic()
        self.process = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            text=True, env=env,
        )  # fmt: skip
        self.peak_rss_kib = 0
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def first(self, text: str) -> float | None:
        return next((t for t, line in self.lines if text in line), None)

    def wait_for(self, text: str, timeout: float) -> float:
        deadline = time.monotonic() + timeout
        while (found := self.first(text)) is None:
            if self.process.poll() is not None or time.monotonic() > deadline:
                output = "\n".join(line for _, line in self.lines[-30:])
                raise RuntimeError(f"no '{text}' from {self.process.args[2]}:\n{output}")
            self.sample_rss()
            time.sleep(0.02)
        return found

    def sample_rss(self) -> None:
        """Keep the child's peak RSS (VmHWM) while it is alive."""
        try:
            for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    self.peak_rss_kib = max(self.peak_rss_kib, int(line.split()[1]))
        except (OSError, ValueError):
            pass

    def stop(self, timeout: float = 15.0) -> int | None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode


def _sampling_file(folder: Path, sampler: str) -> tuple[Path, str]:
    if sampler != "tiny":
        return config_path("sampling.yaml"), sampler
    from edf_ros.bench.core import TINY_STEPS

    schedules = yaml.safe_load(config_path("sampling.yaml").read_text())
    path = folder / "sampling.yaml"
    path.write_text(yaml.safe_dump({"tiny": {**schedules["default"], **TINY_STEPS}}))
    return path, "tiny"


def measure_infer_node(
    checkpoint_dir: Path,
    scene: PointCloud,
    grasp: PointCloud,
    calls: int,
    sampler: str,
    work_dir: Path,
    domain_id: int,
    torch_threads: int = 0,
    timeout_s: float = 300.0,
) -> dict:
    """Start a client, then infer_node; time the node until the client sees its service;
    make ``calls`` SamplePoses calls per stage with the clouds inside the requests."""
    work_dir.mkdir(parents=True, exist_ok=True)
    scene.save_npz(work_dir / "scene.npz")
    grasp.save_npz(work_dir / "grasp.npz")
    sampling_file, section = _sampling_file(work_dir, sampler)
    env = ros_environment(domain_id)
    out = work_dir / "client.json"
    client = _Child(
        [sys.executable, "-m", "edf_ros.ros.bench_client", "--scene", str(work_dir / "scene.npz"),
         "--grasp", str(work_dir / "grasp.npz"), "--calls", str(calls), "--out", str(out),
         "--timeout", str(timeout_s)],
        env,
    )  # fmt: skip
    node = None
    try:
        client.wait_for("WAITING", 60)
        node = _Child(
            [sys.executable, "-m", "edf_ros.ros.infer_node", "--ros-args", "--params-file",
             str(config_path("infer_node.yaml")), "-p", f"checkpoint_dir:={checkpoint_dir}",
             "-p", f"sampling_file:={sampling_file}", "-p", f"sampler:={section}",
             "-p", f"torch_threads:={torch_threads}"],
            env,
        )  # fmt: skip
        ready_log = node.wait_for("]: ready", 120) - node.started
        client.wait_for("SERVICE SEEN", 60)
        while client.process.poll() is None:
            node.sample_rss()
            if node.process.poll() is not None:
                raise RuntimeError("infer_node exited while serving the benchmark client")
            time.sleep(0.05)
        node.sample_rss()
        if client.process.returncode != 0 or not out.exists():
            output = "\n".join(line for _, line in client.lines[-30:])
            raise RuntimeError(f"benchmark client failed:\n{output}")
    finally:
        if node is not None:
            node.stop()
        client.stop()
    result = json.loads(out.read_text())
    measured = {}
    for stage in ("pick", "place"):
        timed = [c for c in result["calls"] if c["stage"] == stage and not c["warmup"]]
        ok = [c for c in timed if c["success"]]
        measured[stage] = {
            "calls": len(timed),
            "successes": len(ok),
            "messages": sorted({c["message"] for c in timed if not c["success"]}),
            "round_trip": summarize([c["round_trip_s"] for c in ok]) if ok else None,
            "inference": summarize([c["inference_s"] for c in ok]) if ok else None,
            "ros_overhead": summarize([c["round_trip_s"] - c["inference_s"] for c in ok])
            if ok
            else None,
        }
    return {
        "startup_until_service_seen_s": result["service_seen_monotonic"] - node.started,
        "startup_until_ready_log_s": ready_log,
        "peak_rss_mb": node.peak_rss_kib / 1024,
        "peak_rss_method": "VmHWM of /proc/<pid>/status, sampled every 50 ms until exit",
        "sampler": section,
        "torch_threads": torch_threads,
        "request_scene_points": len(scene),
        "request_grasp_points": len(grasp),
        "domain_id": domain_id,
        "discovery_range": "LOCALHOST",
        "stages": measured,
        "overhead_note": "round trip minus the node's inference_time: DDS transport, "
        "(de)serialization, executor, and the node's PointCloud2 decode + crop + downsample "
        "of the clouds in the request",
    }


NODE_PARAMS = {
    "perception_node": ("perception_node.yaml", "subscribed, latched outputs advertised"),
    "mock_robot_node": ("mock_robot_node.yaml", "world built, first scene cloud published"),
}
"""The other nodes whose start-up the bench measures: parameter file, what 'ready' means."""


def measure_node_startup(node_name: str, domain_id: int, settle_s: float = 1.0) -> dict:
    """Start ``node_name`` with its shipped parameters; time it to its 'ready' log line
    (see ``NODE_PARAMS``), keep its peak RSS for ``settle_s`` more seconds, then stop it."""
    params, ready_means = NODE_PARAMS[node_name]
    node = _Child(
        [sys.executable, "-m", f"edf_ros.ros.{node_name}", "--ros-args", "--params-file",
         str(config_path(params))],
        ros_environment(domain_id),
    )  # fmt: skip
    try:
        ready = node.wait_for("]: ready", 120) - node.started
        deadline = time.monotonic() + settle_s
        while time.monotonic() < deadline:
            node.sample_rss()
            time.sleep(0.05)
    finally:
        code = node.stop()
    return {
        "startup_until_ready_log_s": ready,
        "peak_rss_mb": node.peak_rss_kib / 1024,
        "exit_code": code,
        "ready_means": ready_means,
    }
