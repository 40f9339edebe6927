"""`python -m xr1_msgs_py bag play`: a bag written by xr1's recorder (BagWriter) is replayed
by the real command onto its topics, received here by an rclpy listener: recorded types,
recorded relative times (scaled by --rate), /clock, --loop, and a truncated bag."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from msgs_helpers import ROOT, cli_args

from xr1_policy_node.harness import SpinningNode
from xr1_policy_node.recording import BagWriter, inspect

T0 = 1_000_000_000_000  # bag time of the first message [ns]
WAIT = ("--wait-for-subscribers", "30", "--delay", "0.2")


class Listener(SpinningNode):
    """Subscriptions in a context of their own, spun by a thread; (receive time, msg)."""

    def __init__(self) -> None:
        from geometry_msgs.msg import Twist
        from rclpy.qos import QoSProfile
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from xr1_msgs_py.qos import CLOCK_QOS

        deep = QoSProfile(depth=1000)  # reliable: keeps a fast replay's burst
        super().__init__("bag_test_listener")
        self.got: dict[str, list] = {"/bag/chatter": [], "/bag/twist": [], "/clock": []}
        for topic, cls in [("/bag/chatter", String), ("/bag/twist", Twist)]:
            self.node.create_subscription(cls, topic, self._keep(topic), deep)
        self.node.create_subscription(Clock, "/clock", self._keep("/clock"), CLOCK_QOS)
        self.start()

    def _keep(self, topic: str):
        return lambda msg: self.got[topic].append((time.monotonic(), msg))

    def clear(self) -> None:
        for received in self.got.values():
            received.clear()



@pytest.fixture(scope="module")
def listener():
    lis = Listener()
    yield lis
    lis.close()


def write_bag(path, chatter: int, twist: int, step_ns: int, chunk_size: int = 1 << 20):
    """/bag/chatter every step, /bag/twist every second step from half a step on."""
    from geometry_msgs.msg import Twist
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    writer = BagWriter(path, chunk_size=chunk_size, compression="none")
    writer.add_topic("/bag/chatter", "std_msgs/msg/String")
    writer.add_topic("/bag/twist", "geometry_msgs/msg/Twist")
    items = [(T0 + k * step_ns, "/bag/chatter", String(data=f"m{k}")) for k in range(chatter)]
    items += [(T0 + step_ns // 2 + 2 * k * step_ns, "/bag/twist", Twist()) for k in range(twist)]
    for stamp, topic, msg in sorted(items, key=lambda i: i[0]):
        if topic == "/bag/twist":
            msg.linear.x = float((stamp - T0 - step_ns // 2) // (2 * step_ns))
        writer.write(topic, serialize_message(msg), stamp)
    writer.close()
    return writer.file_path


def play(*args: str, timeout: float = 90) -> subprocess.CompletedProcess:
    return subprocess.run(cli_args("bag", "play", *args), cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_play_at_recorded_times_scaled_by_rate_with_clock(listener, tmp_path):
    write_bag(tmp_path / "bag", chatter=11, twist=5, step_ns=100_000_000)  # 1.0 s of recording
    listener.clear()
    done = play(str(tmp_path / "bag"), "--rate", "2", "--clock", "50", *WAIT)
    assert done.returncode == 0, done.stderr
    assert "Playing" in done.stdout and "16 messages on 2 topics, 1.000 s" in done.stdout
    assert "Played 16 messages" in done.stdout
    time.sleep(0.5)
    chatter, twist = listener.got["/bag/chatter"], listener.got["/bag/twist"]
    assert [m.data for _, m in chatter] == [f"m{k}" for k in range(11)]
    assert [m.linear.x for _, m in twist] == [0.0, 1.0, 2.0, 3.0, 4.0]
    # Receive times keep the recorded spacing at rate 2: 0.05 s per chatter step.
    first = chatter[0][0]
    for k, (t, _) in enumerate(chatter):
        assert abs((t - first) - k * 0.05) < 0.1, [round(t - first, 3) for t, _ in chatter]
    for k, (t, _) in enumerate(twist):
        assert abs((t - first) - (0.025 + k * 0.1)) < 0.1
    clocks = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in listener.got["/clock"]]
    assert len(clocks) >= 5 and clocks == sorted(clocks)
    assert T0 <= clocks[0] and clocks[-1] == T0 + 1_000_000_000


def test_truncated_bag_plays_its_readable_part_and_says_where_it_stopped(listener, tmp_path):
    path = write_bag(tmp_path / "bag", chatter=60, twist=0, step_ns=10_000_000, chunk_size=400)
    data = path.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    data_end = inspect(path).readable_bytes  # end of the data section (before the summary)
    (cut / "cut_0.mcap").write_bytes(data[:data_end // 2])  # half-way into a chunk, say
    report = inspect(cut)
    assert not report.ok and 0 < report.message_count < 60
    listener.clear()
    done = play(str(cut), "--rate", "5", *WAIT)
    assert done.returncode == 0, done.stderr
    assert f"Played {report.message_count} messages" in done.stdout
    warning = [line for line in done.stderr.splitlines() if line.startswith("WARNING")]
    assert len(warning) == 1 and "is damaged, playback stopped there" in warning[0]
    assert report.error in warning[0] and "truncated" in warning[0]
    time.sleep(0.5)
    assert [m.data for _, m in listener.got["/bag/chatter"]] == [
        f"m{k}" for k in range(report.message_count)]

    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all")
    done = play(str(junk))
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.strip() == (f"error: nothing to play in {junk}: not an MCAP file "
                                   "(bad magic at byte 0)")
    done = play(str(tmp_path / "missing"))
    assert done.returncode == 1 and "does not exist" in done.stderr


def test_loop_plays_again_until_interrupted(listener, tmp_path):
    write_bag(tmp_path / "bag", chatter=3, twist=0, step_ns=50_000_000)
    listener.clear()
    proc = subprocess.Popen(cli_args("bag", "play", str(tmp_path / "bag"), "--loop", *WAIT),
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(listener.got["/bag/chatter"]) < 7 and time.monotonic() < deadline:
            time.sleep(0.05)
        got = [m.data for _, m in listener.got["/bag/chatter"][:7]]
        # The bag's three messages again and again, in order (a loaded machine may lose the
        # very first one to discovery, so the cycle may start anywhere).
        assert len(got) == 7 and got[0] in ("m0", "m1", "m2"), got
        k = int(got[0][1])
        assert got == [f"m{(k + i) % 3}" for i in range(7)], got
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert out.count("Played 3 messages") >= 1, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
