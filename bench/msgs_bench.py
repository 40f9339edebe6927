"""Message-layer benchmark: conversion cost, and latency / loss between two processes.

Figures (printed, returned by run(), never asserted):
- conversion cost alone, in-process: numpy_to_image / image_to_numpy for 224x224 and
  640x480 rgb8, side by side with two naive paths (`msg.data = img.tobytes()` +
  `np.array(msg.data)`, and per-element `tolist()`), JointState and ActionChunk;
- end to end between two processes on real rclpy (Fast DDS), sensor QoS as the stack uses
  it, conversions included on both ends (sender: numpy -> msg, receiver: msg -> numpy):
  3 x 224x224 rgb8 cameras + JointState at 30 Hz, and 640x480 rgb8 at 30 Hz (ours and the
  naive copy path). Latency = receive time - header stamp (both CLOCK_REALTIME).
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from xr1_msgs_py import (  # noqa: E402
    ActionChunkData,
    JointArrays,
    chunk_to_msg,
    image_to_numpy,
    joint_state_to_numpy,
    msg_to_chunk,
    ns_to_stamp,
    numpy_to_image,
    numpy_to_joint_state,
    stamp_to_ns,
)

RATE_HZ = 30.0
DURATION_S = 10.0
JOINTS = [f"joint_{i}" for i in range(26)]


def _time_us(fn, n: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n * 1e6


def _naive_to_msg(img: np.ndarray):
    from sensor_msgs.msg import Image

    msg = Image(height=img.shape[0], width=img.shape[1], encoding="rgb8", step=img.shape[1] * 3)
    msg.data = img.tobytes()
    return msg


def _naive_to_numpy(msg) -> np.ndarray:
    return np.array(msg.data, dtype=np.uint8).reshape(msg.height, msg.width, 3)


def _naive_list_to_msg(img: np.ndarray):
    from sensor_msgs.msg import Image

    msg = Image(height=img.shape[0], width=img.shape[1], encoding="rgb8", step=img.shape[1] * 3)
    msg.data = img.ravel().tolist()
    return msg


def conversion_costs() -> dict[str, float]:
    out: dict[str, float] = {}
    rng = np.random.default_rng(0)
    for h, w in ((224, 224), (480, 640)):
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        msg = numpy_to_image(img)
        key = f"{w}x{h}"
        n = 300 if h == 224 else 100
        ours = _time_us(lambda img=img: numpy_to_image(img), n) + _time_us(
            lambda msg=msg: image_to_numpy(msg), n)
        naive = _time_us(lambda img=img: _naive_to_msg(img), n) + _time_us(
            lambda msg=msg: _naive_to_numpy(msg), n)
        naive_list = _time_us(lambda img=img: _naive_list_to_msg(img), 3) + _time_us(
            lambda msg=msg: np.array(list(msg.data), dtype=np.uint8), 3)
        out[f"image_{key}_to_msg_us"] = _time_us(lambda img=img: numpy_to_image(img), n)
        out[f"image_{key}_to_numpy_us"] = _time_us(lambda msg=msg: image_to_numpy(msg), n)
        out[f"image_{key}_both_ways_us"] = ours
        out[f"image_{key}_naive_bytes_both_ways_us"] = naive
        out[f"image_{key}_naive_list_both_ways_us"] = naive_list
        out[f"image_{key}_naive_bytes_over_ours"] = naive / ours
        out[f"image_{key}_naive_list_over_ours"] = naive_list / ours
    pos = rng.normal(size=len(JOINTS))
    js = numpy_to_joint_state(JOINTS, pos, pos, pos)
    order = JOINTS[::-1]
    out["joint_state_26_to_msg_us"] = _time_us(lambda: numpy_to_joint_state(JOINTS, pos, pos, pos), 2000)
    out["joint_state_26_to_numpy_reordered_us"] = _time_us(lambda: joint_state_to_numpy(js, order), 2000)
    chunk = ActionChunkData(actions=rng.normal(size=(30, 19)).astype(np.float32), stamp=1.0,
                            chunk_id=1, episode_id=0, step_dt=1 / 30, layout_version="v1",
                            reference=JointArrays(tuple(JOINTS), pos))
    cmsg = chunk_to_msg(chunk)
    out["action_chunk_30x19_to_msg_us"] = _time_us(lambda: chunk_to_msg(chunk), 2000)
    out["action_chunk_30x19_to_data_us"] = _time_us(lambda: msg_to_chunk(cmsg), 2000)
    return out


# ----------------------------------------------------------------------------- two processes

SCENARIOS = {
    "cams3_224_js": {"cameras": 3, "h": 224, "w": 224, "joint_state": True, "naive": False},
    "cam_640x480": {"cameras": 1, "h": 480, "w": 640, "joint_state": False, "naive": False},
    "cam_640x480_naive": {"cameras": 1, "h": 480, "w": 640, "joint_state": False, "naive": True},
    "cam_640x480_reliable": {"cameras": 1, "h": 480, "w": 640, "joint_state": False, "naive": False,
                             "reliable": True},
}


def _qos(sc: dict):
    from xr1_msgs_py.qos import CHUNK_QOS, SENSOR_QOS

    return CHUNK_QOS if sc.get("reliable") else SENSOR_QOS


def sender(name: str) -> None:
    """Subprocess: publish the scenario at 30 Hz for DURATION_S, print counts as JSON."""
    import rclpy
    from sensor_msgs.msg import Image, JointState

    from xr1_msgs_py.transport import configure_fastdds

    configure_fastdds()  # before rclpy.init; a no-op when XR1_FASTDDS_PROFILE=0
    sc = SCENARIOS[name]
    rclpy.init()
    node = rclpy.create_node("msgs_bench_sender")
    cams = [node.create_publisher(Image, f"/bench/cam{i}", _qos(sc)) for i in range(sc["cameras"])]
    js_pub = node.create_publisher(JointState, "/bench/joint_states", _qos(sc)) if sc["joint_state"] else None
    pubs = cams + ([js_pub] if js_pub else [])
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() < 1 for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 256, (sc["h"], sc["w"], 3), dtype=np.uint8) for _ in range(4)]
    pos = np.zeros(len(JOINTS))
    sent = {p.topic_name: 0 for p in pubs}
    period = 1.0 / RATE_HZ
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < DURATION_S:
        delay = start + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for pub in cams:
            frame = frames[k % len(frames)]
            if sc["naive"]:
                msg = _naive_to_msg(frame)
            else:
                msg = numpy_to_image(frame, "rgb8")
            msg.header.stamp = ns_to_stamp(time.time_ns())
            pub.publish(msg)
            sent[pub.topic_name] += 1
        if js_pub:
            js_pub.publish(numpy_to_joint_state(JOINTS, pos + k, stamp=ns_to_stamp(time.time_ns())))
            sent[js_pub.topic_name] += 1
        k += 1
    time.sleep(1.0)
    print(json.dumps(sent), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def two_process(name: str, profile: bool = True) -> dict[str, float]:
    """Run receiver (and, from it, the sender) as subprocesses; `profile`: xr1's Fast DDS
    profile (transport.py) or Fast DDS's defaults, for both processes."""
    env = dict(os.environ)
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        env.pop(var, None)
    env["XR1_FASTDDS_PROFILE"] = "1" if profile else "0"
    done = subprocess.run([sys.executable, __file__, "--receiver", name], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    if done.returncode != 0:
        raise RuntimeError(f"receiver of {name} failed: {done.stderr[-2000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    suffix = "" if profile else "_fastdds_default_profile"
    return {k.replace(name, name + suffix, 1): v for k, v in out.items()}


def receiver(name: str) -> dict[str, float]:
    """Subprocess: subscribe, start the sender, collect latencies until it is done."""
    import rclpy

    from xr1_msgs_py.transport import configure_fastdds

    configure_fastdds()  # before rclpy.init; a no-op when XR1_FASTDDS_PROFILE=0
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image, JointState

    sc = SCENARIOS[name]
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("msgs_bench_receiver", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    lat: dict[str, list[float]] = {}
    checksum = 0

    def on_image(topic: str):
        def cb(msg) -> None:
            nonlocal checksum
            arr = _naive_to_numpy(msg) if sc["naive"] else image_to_numpy(msg)
            checksum += int(arr[0, 0, 0])  # touch the pixels as a consumer would
            lat[topic].append((time.time_ns() - stamp_to_ns(msg.header.stamp)) * 1e-6)
        return cb

    def on_js(msg) -> None:
        joint_state_to_numpy(msg, JOINTS)
        lat["/bench/joint_states"].append((time.time_ns() - stamp_to_ns(msg.header.stamp)) * 1e-6)

    for i in range(sc["cameras"]):
        lat[f"/bench/cam{i}"] = []
        node.create_subscription(Image, f"/bench/cam{i}", on_image(f"/bench/cam{i}"), _qos(sc))
    if sc["joint_state"]:
        lat["/bench/joint_states"] = []
        node.create_subscription(JointState, "/bench/joint_states", on_js, _qos(sc))
    proc = subprocess.Popen([sys.executable, __file__, "--sender", name], stdout=subprocess.PIPE,
                            text=True, cwd=ROOT)
    try:
        while proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        sent = json.loads(proc.stdout.read().strip().splitlines()[-1])
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    out: dict[str, float] = {}
    all_lat = [v for vals in lat.values() for v in vals]
    cams = [t for t in lat if "cam" in t]
    cam_lat = [v for t in cams for v in lat[t]]
    out[f"{name}_image_p50_ms"] = float(np.percentile(cam_lat, 50)) if cam_lat else float("nan")
    out[f"{name}_image_p99_ms"] = float(np.percentile(cam_lat, 99)) if cam_lat else float("nan")
    if sc["joint_state"]:
        js = lat["/bench/joint_states"]
        out[f"{name}_joint_state_p50_ms"] = float(np.percentile(js, 50)) if js else float("nan")
        out[f"{name}_joint_state_p99_ms"] = float(np.percentile(js, 99)) if js else float("nan")
    total_sent = sum(sent.values())
    out[f"{name}_sent"] = total_sent
    out[f"{name}_lost"] = total_sent - len(all_lat)
    out[f"{name}_loss_pct"] = 100.0 * (total_sent - len(all_lat)) / max(total_sent, 1)
    return out


def run() -> dict:
    # Own discovery domain on localhost, as the tests do, unless the caller chose one.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
    results: dict = {}
    results.update(conversion_costs())
    only = os.environ.get("MSGS_BENCH_ONLY")
    for name in SCENARIOS:
        if not only or name in only.split(","):
            results.update(two_process(name))
    if not only or "cam_640x480" in only.split(","):
        results.update(two_process("cam_640x480", profile=False))
    if "cam_640x480_naive_image_p50_ms" in results and "cam_640x480_image_p50_ms" in results:
        results["e2e_640x480_p50_naive_over_ours"] = (
            results["cam_640x480_naive_image_p50_ms"] / results["cam_640x480_image_p50_ms"])
    for key, value in results.items():
        print(f"{key:48s} {value:12.3f}" if isinstance(value, float) else f"{key:48s} {value:12d}")
    return results


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--sender":
        sender(sys.argv[2])
    elif len(sys.argv) == 3 and sys.argv[1] == "--receiver":
        print(json.dumps(receiver(sys.argv[2])), flush=True)
    else:
        run()
