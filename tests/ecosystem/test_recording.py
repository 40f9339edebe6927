"""Recording: rosbag2 MCAP written by EpisodeRecorder / the `record` command, read by rosbags.

The ROS tests run a real publisher process and a real recorder process on the test's
ROS_DOMAIN_ID (tests/conftest.py), and read the bags with rosbags (an independent reader).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import episode_data as ep
import pytest
import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from xr1_msgs_py.bag.cdr import trim_cdr
from xr1_msgs_py.bag.schema import message_schema
from xr1_policy_node.recording import (
    BagWriter,
    EpisodeRecorder,
    RecordingError,
    inspect,
    recover,
)

HERE = Path(__file__).resolve().parent
PY = sys.executable


def read_bag(path: Path) -> dict[str, list]:
    """topic -> deserialised messages, in log-time order, via rosbags only."""
    out: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def step_of(topic: str, msg) -> int:
    if topic == ep.INSTRUCTION:
        return int(msg.data.rsplit("#", 1)[1])
    if topic == ep.CMD_VEL:
        return round(msg.linear.x / 0.001)
    return int(msg.header.frame_id.removeprefix("step"))


def expected_steps(topic: str, steps: int) -> list[int]:
    return [s for s in range(steps) if topic in ep.topics_at(s)]


def serialised_episode(steps: int) -> list[tuple[str, bytes, int]]:
    from rclpy.serialization import serialize_message

    return [(t, serialize_message(ep.build(s, t)), 1_000_000_000 + s * 33_333_333)
            for s in range(steps) for t in ep.topics_at(s)]


# --- definitions and serialisation -----------------------------------------------------------
def test_schema_is_the_installed_definition_plus_dependencies():
    schema = message_schema("xr1_msgs/msg/ActionChunk")
    msg_file = Path(sys.prefix, "share/xr1_msgs/msg/ActionChunk.msg")
    assert schema.text.startswith(msg_file.read_text().rstrip("\n"))
    sections = schema.text.split("=" * 80 + "\n")
    names = [s.splitlines()[0] for s in sections[1:]]
    assert names == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time",
                     "MSG: sensor_msgs/JointState"]
    assert schema.type_hash.startswith("RIHS01_")
    # rosbags parses every section, and the hash it computes equals the installed one.
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(sections[0], "xr1_msgs/msg/ActionChunk"))
    assert store.hash_rihs01("xr1_msgs/msg/ActionChunk") == schema.type_hash


def test_trimmed_rclpy_serialisation_equals_an_independent_encoder():
    from rclpy.serialization import serialize_message

    store = get_typestore(Stores.ROS2_JAZZY)
    for topic in ep.TOPICS:
        if ep.TYPES[topic].startswith("xr1_msgs"):
            continue
        data = trim_cdr(ep.TYPES[topic], serialize_message(ep.build(3, topic)))
        msg = store.deserialize_cdr(data, ep.TYPES[topic])
        ep.check(3, topic, msg)
        # Same length as rosbags' own encoding (padding bytes may differ: Fast CDR leaves
        # them uninitialised).
        assert len(store.serialize_cdr(msg, ep.TYPES[topic])) == len(data), topic


# --- writer, reader, truncation --------------------------------------------------------------
def test_bag_reads_back_with_rosbags_mcap_and_inspect(tmp_path):
    writer = BagWriter(tmp_path / "bag", chunk_size=20_000)
    items = serialised_episode(40)
    for topic in ep.TOPICS:
        writer.add_topic(topic, ep.TYPES[topic])
    for topic, data, t in items:
        writer.write(topic, data, t)
    writer.close()
    got = read_bag(tmp_path / "bag")
    for topic in ep.TOPICS:
        assert [step_of(topic, m) for m in got[topic]] == expected_steps(topic, 40)
        for m in got[topic]:
            ep.check(step_of(topic, m), topic, m)
    meta = yaml.safe_load((tmp_path / "bag/metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == len(items)
    # The mcap library decodes every message from the embedded schemas alone (as Foxglove does).
    with open(writer.file_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary().statistics.message_count == len(items)
        assert sum(1 for _ in reader.iter_decoded_messages()) == len(items)
    report = inspect(tmp_path / "bag")
    assert report.ok and report.summary and report.message_count == len(items)


def _chunk_message_ends(path: Path) -> list[tuple[int, int]]:
    """(end offset of chunk k, messages in chunks 0..k) from the file's own summary (mcap)."""
    with open(path, "rb") as f:
        indexes = make_reader(f).get_summary().chunk_indexes
        out, total = [], 0
        for index in indexes:
            f.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            total += sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((index.chunk_start_offset + index.chunk_length, total))
    return out


def test_truncated_file_reports_how_far_it_got_and_recovers(tmp_path):
    writer = BagWriter(tmp_path / "bag", chunk_size=8_000)
    for topic in ep.TOPICS:
        writer.add_topic(topic, ep.TYPES[topic])
    for topic, data, t in serialised_episode(60):
        writer.write(topic, data, t)
    writer.close()
    data = writer.file_path.read_bytes()
    ends = _chunk_message_ends(writer.file_path)
    assert len(ends) >= 4
    for k in (0, len(ends) // 2, len(ends) - 2):
        end, count = ends[k]
        cut = end + (ends[k + 1][0] - end) // 2  # half-way into the next chunk
        bag = tmp_path / f"cut{k}"
        bag.mkdir()
        (bag / "x.mcap").write_bytes(data[:cut])
        report = inspect(bag)
        assert not report.ok and "truncated" in report.error
        assert report.message_count == count and report.chunks == k + 1
        assert end <= report.readable_bytes <= cut
        recover(bag, tmp_path / f"rec{k}")
        with Reader(tmp_path / f"rec{k}") as r:
            assert r.message_count == count
            assert sum(1 for _ in r.messages()) == count
    for cut in (0, 5, 8, 30):  # nothing or a torn header: reported, never raised
        bad = tmp_path / f"tiny{cut}.mcap"
        bad.write_bytes(data[:cut])
        assert inspect(bad).message_count == 0 and inspect(bad).error


def test_unwritable_directory_is_a_clear_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    with pytest.raises(RecordingError, match="a_file"):
        EpisodeRecorder(blocker / "episode")
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "old.mcap").write_bytes(b"x")
    with pytest.raises(RecordingError, match="not empty"):
        EpisodeRecorder(tmp_path / "used")


FULL_DISK_SCRIPT = r"""
import resource, signal, sys, time
sys.path.insert(0, sys.argv[2])
import episode_data as ep
from xr1_policy_node.recording import EpisodeRecorder
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))
rec = EpisodeRecorder(sys.argv[1], chunk_size=10_000, flush_interval_s=0.05)
accepted = 0
for step in range(400):
    for topic in ep.topics_at(step):
        accepted += rec.write(topic, ep.build(step, topic), step * 1000)  # never raises
    time.sleep(0.002)
stats = rec.close()
print(accepted, stats.flushed, stats.dropped_after_error, stats.error, sep="|")
"""


def test_full_disk_stops_the_recording_never_the_caller(tmp_path):
    out = subprocess.run([PY, "-c", FULL_DISK_SCRIPT, str(tmp_path / "bag"), str(HERE)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    accepted, flushed, dropped, error = out.stdout.strip().splitlines()[-1].split("|")
    assert "File too large" in error and "bag_0.mcap" in error
    assert int(dropped) > 0 and 0 < int(flushed) < int(accepted)
    report = inspect(tmp_path / "bag")  # what was written before the failure is readable
    assert report.message_count >= int(flushed)


def test_every_write_is_accounted_for(tmp_path):
    rec = EpisodeRecorder(tmp_path / "bag", queue_size=4, flush_interval_s=0.05)
    attempts = 0
    for step in range(300):
        for topic in ep.topics_at(step):
            rec.write(topic, ep.build(step, topic), step)
            attempts += 1
    stats = rec.close()
    assert stats.enqueued + stats.dropped_queue_full == attempts
    assert stats.flushed == stats.written == stats.enqueued and not stats.error
    assert Reader(tmp_path / "bag").__enter__().message_count == stats.flushed


# --- over the ROS graph ----------------------------------------------------------------------
def start_recorder(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [PY, "-m", "xr1_policy_node.recording", "record", "--out", str(out),
         "--flush-interval", "0.2", "--topics", *ep.TOPICS],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def start_publisher(steps: int, rate: float) -> subprocess.Popen:
    return subprocess.Popen([PY, str(HERE / "publish_episode.py"), str(steps), str(rate)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, timeout: float = 120) -> str:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, f"rc={proc.returncode}\n{out}\n{err}"
    return out


def test_record_an_episode_over_ros(tmp_path):
    steps = 60
    recorder = start_recorder(tmp_path / "bag")
    try:
        result = json.loads(finish(start_publisher(steps, 30.0)).strip().splitlines()[-1])
        recorder.send_signal(signal.SIGINT)
        finish(recorder, timeout=60)
    finally:
        recorder.kill()
    got = read_bag(tmp_path / "bag")
    for topic in ep.TOPICS:
        assert result["published"][topic] == len(expected_steps(topic, steps))
        assert [step_of(topic, m) for m in got.get(topic, [])] == expected_steps(topic, steps)
        for m in got[topic]:
            ep.check(step_of(topic, m), topic, m)
    assert inspect(tmp_path / "bag").summary


def test_kill_9_mid_episode_leaves_a_readable_prefix(tmp_path):
    steps, bag = 150, tmp_path / "bag"
    recorder = start_recorder(bag)
    publisher = start_publisher(steps, 30.0)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:  # kill once about half the episode is on disk
            try:
                count = yaml.safe_load((bag / "metadata.yaml").read_text())[
                    "rosbag2_bagfile_information"]["message_count"]
            except (OSError, TypeError, KeyError):
                count = 0
            if count >= 330:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the recorder never flushed 330 messages")
        os.kill(recorder.pid, signal.SIGKILL)
        killed_at = time.time()
        recorder.wait(timeout=30)
        result = json.loads(finish(publisher).strip().splitlines()[-1])
    finally:
        recorder.kill()
        publisher.kill()
    report = inspect(bag)
    assert report.footer and not report.summary, report.describe()  # checkpointed, not closed
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    got = read_bag(bag)  # rosbags reads the killed directory as it is
    total = sum(len(v) for v in got.values())
    assert total == report.message_count
    # metadata.yaml is rewritten right after each chunk reaches the file, so a kill between the
    # two leaves it one chunk behind (never ahead); `recover` makes it exact again.
    assert meta["message_count"] <= total
    # Loss is bounded by the flush interval (0.2 s); 1.5 s of slack for a loaded machine.
    published_before = sum(t < killed_at - 1.5 for t in result["times"])
    assert published_before > 10
    for topic in ep.TOPICS:
        steps_got = [step_of(topic, m) for m in got.get(topic, [])]
        assert steps_got == expected_steps(topic, steps)[: len(steps_got)], topic  # a prefix
        assert len(steps_got) >= len(expected_steps(topic, published_before)), topic
        assert len(steps_got) < len(expected_steps(topic, steps)), topic  # it was mid-way
        for m in got.get(topic, []):
            ep.check(step_of(topic, m), topic, m)
    recover(bag, tmp_path / "recovered")
    assert sum(len(v) for v in read_bag(tmp_path / "recovered").values()) == total
    recovered_meta = yaml.safe_load((tmp_path / "recovered" / "metadata.yaml").read_text())
    assert recovered_meta["rosbag2_bagfile_information"]["message_count"] == total
