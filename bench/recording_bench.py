"""Recording cost: what EpisodeRecorder.write() costs the caller (the control thread), and what
the writer thread sustains, for the xr1 stream (3 x 224x224 rgb8 cameras at 15 Hz, joint states
at 100 Hz, commands at 100 Hz, chunks at ~3 Hz, status at 5 Hz), per chunk compression."""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def _stream(seconds: float):
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import Image, JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    rng = np.random.default_rng(0)
    # Shifted copies of one noise frame: zstd finds the repeats across frames in a chunk, so the
    # size ratio is optimistic for real cameras; the CPU cost per byte is what to read here.
    frame = rng.integers(0, 255, 224 * 224 * 3, dtype=np.uint8)
    names = [f"j{i}" for i in range(25)]
    for tick in range(int(seconds * 100)):
        t_ns = tick * 10_000_000
        yield "/joint_states", JointState(name=names, position=rng.normal(size=25).tolist()), t_ns
        yield "/joint_trajectory_controller/joint_trajectory", JointTrajectory(
            joint_names=names, points=[JointTrajectoryPoint(positions=[0.1] * 25)]), t_ns
        yield "/cmd_vel", Twist(), t_ns
        if tick % 7 == 0:  # ~15 Hz per camera
            for cam in ("ego", "left_wrist", "right_wrist"):
                yield (f"/camera/{cam}/image_raw",
                       Image(height=224, width=224, encoding="rgb8", step=672,
                             data=np.roll(frame, tick).tobytes()), t_ns)


def _drain_rate(compression: str, seconds: float) -> float:
    """MB/s of image payload the writer thread sustains when fed as fast as possible."""
    from xr1_policy_node.recording import EpisodeRecorder

    items = list(_stream(seconds))
    raw = sum(len(getattr(m, "data", b"")) for _, m, _ in items)
    tmp = Path(tempfile.mkdtemp())
    try:
        rec = EpisodeRecorder(tmp / "bag", compression=compression, queue_size=len(items) + 1)
        start = time.perf_counter()
        for topic, msg, t_ns in items:
            rec.write(topic, msg, t_ns)
        rec.close()
        return raw / 1e6 / (time.perf_counter() - start)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _run_one(compression: str, seconds: float) -> dict:
    from xr1_policy_node.recording import EpisodeRecorder

    items = list(_stream(seconds))
    tmp = Path(tempfile.mkdtemp())
    try:
        rec = EpisodeRecorder(tmp / "bag", compression=compression, queue_size=4096)
        call_us = []
        start = time.perf_counter()
        for topic, msg, t_ns in items:
            t0 = time.perf_counter()
            rec.write(topic, msg, t_ns)
            call_us.append((time.perf_counter() - t0) * 1e6)
            # pace like the real stream (100 Hz ticks), so the writer thread competes as live
            if topic == "/cmd_vel":
                time.sleep(max(0.0, start + t_ns / 1e9 + 0.01 - time.perf_counter()))
        stats = rec.close()
        wall = time.perf_counter() - start
        size = sum(p.stat().st_size for p in (tmp / "bag").iterdir())
        raw = sum(len(getattr(m, "data", b"")) for _, m, _ in items)
        return {
            f"{compression}_write_call_p50_us": float(np.percentile(call_us, 50)),
            f"{compression}_write_call_p99_us": float(np.percentile(call_us, 99)),
            f"{compression}_messages": len(items),
            f"{compression}_dropped": stats.dropped_queue_full + stats.dropped_after_error,
            f"{compression}_bag_mb": size / 1e6,
            f"{compression}_image_payload_mb": raw / 1e6,
            f"{compression}_wall_s": wall,
            f"{compression}_stream_s": seconds,
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run() -> dict:
    seconds = 10.0
    out: dict = {"stream_seconds": seconds}
    for compression in ("none", "zstd"):
        out.update(_run_one(compression, seconds))
        out[f"{compression}_drain_mb_per_s"] = _drain_rate(compression, 5.0)
    out["zstd_size_ratio_vs_none"] = out["zstd_bag_mb"] / out["none_bag_mb"]
    print(f"recording a {seconds:.0f} s xr1 stream ({out['none_messages']} messages, "
          f"{out['none_image_payload_mb']:.1f} MB of images):")
    for c in ("none", "zstd"):
        print(f"  {c:5s}: write() p50 {out[f'{c}_write_call_p50_us']:.1f} us, "
              f"p99 {out[f'{c}_write_call_p99_us']:.1f} us; bag {out[f'{c}_bag_mb']:.1f} MB; "
              f"dropped {out[f'{c}_dropped']}; writer drains "
              f"{out[f'{c}_drain_mb_per_s']:.0f} MB/s (stream needs "
              f"{out['none_image_payload_mb'] / seconds:.1f} MB/s)")
    print(f"  zstd/none bag size: {out['zstd_size_ratio_vs_none']:.2f} (shifted noise frames)")
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
