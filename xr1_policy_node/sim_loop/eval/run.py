"""Sim-in-the-loop evaluation: the sim bridge and the unchanged policy node as processes.

One bridge and one node stay up; every episode is a `/sim/reset {"seed": s}` (the bridge
draws the scene from (s, its episode counter) and republishes the instruction), then the run
waits on `/sim/milestones` until the cube is placed or the episode time (sim s) runs out.
Latencies come from the node's `/xr1/status` (inference p50/p99, observation-to-command p50).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from xr1_msgs_py.matching import wait_for_subscribers
from xr1_policy_node import served
from xr1_policy_node.harness import Children, SpinningNode

ROOT = Path(__file__).resolve().parents[3]
MILESTONES = ("reached", "grasped", "lifted", "placed")


def parse_seeds(text: str) -> tuple[int, ...]:
    """--seeds: A:B (a range) or a,b,c."""
    if ":" in text:
        a, b = text.split(":", 1)
        return tuple(range(int(a), int(b)))
    return tuple(int(s) for s in text.split(",") if s)


@dataclass(frozen=True)
class EvalOptions:
    checkpoint: str = served.CHECKPOINT
    sim_config: str = served.SIM_CONFIG
    node_config: str = served.NODE_CONFIG
    seeds: tuple[int, ...] = tuple(range(20))
    speed: float = 1.0  # sim s per wall s
    episode_s: float = 25.0  # sim s per episode before it counts as failed
    settle_s: float = 0.3  # sim s after `placed` before the next reset
    startup_timeout_s: float = 180.0
    torch_threads: int = 1  # OMP threads of the node's inference (2+ spin on a busy machine)
    phrasings: str = ""  # instruction wording set for the bridge (sim_bridge/phrasings.py); "": the config's
    log_dir: str = "build/eval/logs"


@dataclass
class EpisodeOutcome:
    seed: int
    target: str
    instruction: str
    success: bool
    milestones: dict[str, bool]
    sim_time: float  # s from reset to success (or to the time limit)
    status: dict[str, float] = field(default_factory=dict)  # node latencies at episode end
    # The sim's joint-command counters over the episode (/sim/stats, 1 Hz: +-1 s at the ends):
    # accepted, rejected (e.g. late: ended before they arrived), watchdog_arm_trips.
    sim_commands: dict[str, int] = field(default_factory=dict)


class _Monitor(SpinningNode):
    """rclpy listener for /sim/task, /sim/milestones, /clock, /xr1/status; publishes resets.

    namespace ("/robot1"): the same topics under it (the bridge's clock remapped there too);
    status_topic: where that namespace's policy status is (relative to it)."""

    def __init__(self, namespace: str = "", status_topic: str = "") -> None:
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String
        from xr1_msgs.msg import PolicyStatus

        from xr1_msgs_py import CLOCK_QOS, INSTRUCTION_QOS, LATCHED_QOS, STATUS_QOS, topics

        ns = namespace.rstrip("/")
        status_topic = status_topic or topics.STATUS
        super().__init__("xr1_eval" + ns.replace("/", "_"))
        self.lock = threading.Lock()
        self.task: dict = {}
        self.milestones: dict = {}
        self.clock = 0.0
        self.status = None
        self.sim_stats: dict = {}
        n = self.node
        n.create_subscription(String, f"{ns}/{topics.SIM_TASK}", lambda m: self._set("task", json.loads(m.data)), LATCHED_QOS)
        n.create_subscription(String, f"{ns}/{topics.SIM_MILESTONES}",
                              lambda m: self._set("milestones", json.loads(m.data)), LATCHED_QOS)
        n.create_subscription(Clock, f"{ns}/clock",
                              lambda m: self._set("clock", m.clock.sec + m.clock.nanosec * 1e-9), CLOCK_QOS)
        n.create_subscription(PolicyStatus, f"{ns}/{status_topic}", lambda m: self._set("status", m), STATUS_QOS)
        n.create_subscription(String, f"{ns}/{topics.SIM_STATS}",
                              lambda m: self._set("sim_stats", json.loads(m.data)), 10)
        self.pub_reset = n.create_publisher(String, f"{ns}/{topics.SIM_RESET}", 10)
        self.pub_instruction = n.create_publisher(String, f"{ns}/{topics.INSTRUCTION}", INSTRUCTION_QOS)
        self._String = String
        self.start()

    def _set(self, name: str, value: object) -> None:
        with self.lock:
            setattr(self, name, value)

    def get(self, name: str):
        with self.lock:
            return getattr(self, name)

    def reset(self, seed: int, target: str = "") -> None:
        """target (a cube colour): that cube is named instead of the seed's draw."""
        spec = {"seed": seed, **({"target": target} if target else {})}
        self._publish(self.pub_reset, json.dumps(spec))

    def instruct(self, text: str) -> None:
        self._publish(self.pub_instruction, text)

    def _publish(self, pub, text: str, match_timeout_s: float = 30.0) -> None:
        # Hearing the bridge's /sim/task does not mean it has discovered this publisher yet
        # (discovery is per endpoint pair); a message published before the match is lost.
        if wait_for_subscribers([pub], match_timeout_s):
            raise TimeoutError(f"nothing subscribes to {pub.topic_name} after "
                               f"{match_timeout_s:.0f} s")
        pub.publish(self._String(data=text))



def _wait(pred, timeout_s: float, what: str, procs: Children) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        procs.check_alive(what)
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(0.05)


def _status_dict(s) -> dict[str, float]:
    if s is None:
        return {}
    return {k: float(getattr(s, k)) for k in (
        "inference_latency_p50", "inference_latency_p99", "end_to_end_latency_p50",
        "end_to_end_latency_p99", "preprocess_latency_p50", "chunks_received", "chunks_dropped",
        "actions_dropped", "clamps_total")} | {"mode": s.mode_name}


def evaluate(opt: EvalOptions, progress: bool = True) -> list[EpisodeOutcome]:
    log_dir = ROOT / opt.log_dir
    log_dir.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    phrasings = ["--ros-args", "-p", f"phrasings:={opt.phrasings}"] if opt.phrasings else []
    procs = Children(log_dir, env={"OMP_NUM_THREADS": str(opt.torch_threads)})
    procs.start("bridge", [py, "-m", "sim_bridge", "--config", opt.sim_config,
                           "--seed", str(opt.seeds[0]), "--speed", str(opt.speed), *phrasings])
    procs.start("node", [py, "-m", "xr1_policy_node", "--config", opt.node_config,
                         "--checkpoint", str(opt.checkpoint)])
    mon = _Monitor()
    outcomes: list[EpisodeOutcome] = []
    try:
        _wait(lambda: mon.get("task") and mon.get("status") is not None, opt.startup_timeout_s,
              "the bridge's /sim/task and the node's /xr1/status", procs)
        for seed in opt.seeds:
            outcomes.append(_episode(mon, seed, opt, procs))
            o = outcomes[-1]
            if progress:
                reached = [m for m in MILESTONES if o.milestones.get(m)]
                print(f"[eval] seed {seed:3d} {o.target:5s} {'SUCCESS' if o.success else 'fail   '} "
                      f"{o.sim_time:5.1f} s  milestones {reached}  inference p50 "
                      f"{1e3 * o.status.get('inference_latency_p50', float('nan')):.0f} ms",
                      flush=True)
    finally:
        mon.close()
        procs.stop_all()
    return outcomes


def _episode(mon: _Monitor, seed: int, opt: EvalOptions, procs: Children) -> EpisodeOutcome:
    return run_episodes({"": mon}, {"": seed}, {}, opt.episode_s, opt.settle_s, opt.speed,
                        procs)[""]


def run_episodes(mons: dict[str, _Monitor], seeds: dict[str, int], targets: dict[str, str],
                 episode_s: float, settle_s: float, speed: float,
                 procs: Children) -> dict[str, EpisodeOutcome]:
    """One episode on every monitored robot at once (key: its namespace): each is reset to its
    seed (and target, where given) and instructed; returns when every robot has placed its
    cube and settled, or its episode time is up."""
    before = {k: m.get("task").get("episode_id", -1) for k, m in mons.items()}
    for k, m in mons.items():
        m.reset(seeds[k], targets.get(k, ""))
    what = ", ".join(f"{k or 'robot'} to seed {seeds[k]}" for k in mons)
    _wait(lambda: all(m.get("task").get("episode_id", -1) != before[k] for k, m in mons.items()),
          30.0, f"reset of {what}", procs)
    tasks = {k: m.get("task") for k, m in mons.items()}
    # The sim clock restarts with the episode; the node resyncs on that jump and may miss the
    # bridge's own instruction while it does, so the instruction is sent again shortly after.
    time.sleep(0.3)
    t0 = {k: m.get("clock") for k, m in mons.items()}
    stats0 = {k: _command_counters(m.get("sim_stats")) for k, m in mons.items()}
    start_wall = time.monotonic()
    _wait(lambda: all(m.get("clock") - t0[k] >= 0.3 for k, m in mons.items()), 30.0,
          "sim time after reset", procs)
    for k, m in mons.items():
        m.instruct(tasks[k]["instruction"])
    placed_at: dict[str, float] = {}
    while True:
        now = {k: m.get("clock") - t0[k] for k, m in mons.items()}
        for k, m in mons.items():
            if k not in placed_at and m.get("milestones").get("placed"):
                placed_at[k] = now[k]
        if all((k in placed_at and now[k] - placed_at[k] >= settle_s) or now[k] >= episode_s
               for k in mons):
            break
        procs.check_alive(f"the end of {what}")
        if time.monotonic() - start_wall > 4 * episode_s / max(speed, 0.05) + 60:
            raise TimeoutError(f"{what}: a sim clock stalled at {now} s")
        time.sleep(0.05)
    out = {}
    for k, m in mons.items():
        ms, task = m.get("milestones"), tasks[k]
        out[k] = EpisodeOutcome(seeds[k], task.get("target", "?"), task.get("instruction", ""),
                                bool(ms.get("placed")), {x: bool(ms.get(x)) for x in MILESTONES},
                                placed_at.get(k, m.get("clock") - t0[k]),
                                _status_dict(m.get("status")),
                                {c: n - stats0[k].get(c, 0)
                                 for c, n in _command_counters(m.get("sim_stats")).items()})
    return out


def _command_counters(stats: dict) -> dict[str, int]:
    return {k: int(stats[k]) for k in ("accepted", "rejected", "watchdog_arm_trips") if k in stats}


def summarise(outcomes: list[EpisodeOutcome]) -> dict[str, object]:
    n = max(1, len(outcomes))
    lat = [o.status for o in outcomes if o.status]
    last = lat[-1] if lat else {}
    succ = [o.sim_time for o in outcomes if o.success]
    return {
        "episodes": len(outcomes),
        "success_rate": sum(o.success for o in outcomes) / n,
        "progress": {m: sum(o.milestones[m] for o in outcomes) / n for m in MILESTONES},
        "mean_time_to_success_s": sum(succ) / len(succ) if succ else None,
        "inference_latency_p50_ms": 1e3 * last.get("inference_latency_p50", float("nan")),
        "inference_latency_p99_ms": 1e3 * last.get("inference_latency_p99", float("nan")),
        "end_to_end_latency_p50_ms": 1e3 * last.get("end_to_end_latency_p50", float("nan")),
        "end_to_end_latency_p99_ms": 1e3 * last.get("end_to_end_latency_p99", float("nan")),
        "by_target": {t: sum(o.success for o in outcomes if o.target == t)
                      / max(1, sum(o.target == t for o in outcomes)) for t in ("red", "green")},
        "by_phrasing": by_phrasing(outcomes),
        "commands_rejected_fraction": rejected_fraction(outcomes),
        "watchdog_arm_trips": sum(o.sim_commands.get("watchdog_arm_trips", 0) for o in outcomes),
    }


def rejected_fraction(outcomes: list[EpisodeOutcome]) -> float | None:
    """Of the joint commands the sim received during the episodes, the share it rejected."""
    acc = sum(o.sim_commands.get("accepted", 0) for o in outcomes)
    rej = sum(o.sim_commands.get("rejected", 0) for o in outcomes)
    return rej / (acc + rej) if acc + rej else None


def phrasing_of(instruction: str) -> str:
    """The instruction with its colour replaced by {c}: the template it was made from."""
    from sim_bridge.task import COLORS

    words = instruction.split(" ")
    return " ".join("{c}" if w in COLORS else w for w in words)


def by_phrasing(outcomes: list[EpisodeOutcome]) -> dict[str, dict]:
    """Per instruction template: episodes, successes, and whether training saw it."""
    from sim_bridge.task import PHRASINGS

    seen = set(PHRASINGS["train"]) | set(PHRASINGS["canonical"])
    out: dict[str, dict] = {}
    for o in outcomes:
        row = out.setdefault(phrasing_of(o.instruction), {"episodes": 0, "success": 0})
        row["episodes"] += 1
        row["success"] += int(o.success)
    for key, row in out.items():
        row["in_training"] = key in seen
    return dict(sorted(out.items(), key=lambda kv: (not kv[1]["in_training"], kv[0])))


def table(outcomes: list[EpisodeOutcome], summary: dict) -> str:
    lines = ["| seed | target | success | " + " | ".join(MILESTONES) + " | sim s |",
             "|---|---|---|" + "---|" * len(MILESTONES) + "---|"]
    for o in outcomes:
        marks = " | ".join("x" if o.milestones[m] else "" for m in MILESTONES)
        lines.append(f"| {o.seed} | {o.target} | {'yes' if o.success else 'no'} | {marks} | {o.sim_time:.1f} |")
    p = summary["progress"]
    lines.append(f"| **all {summary['episodes']}** | | **{100 * summary['success_rate']:.0f}%** | "
                 + " | ".join(f"{100 * p[m]:.0f}%" for m in MILESTONES) + " | |")
    lines.append("")
    lines += ["| phrasing | in training | success |", "|---|---|---|"]
    for key, row in summary["by_phrasing"].items():
        lines.append(f"| {key} | {'yes' if row['in_training'] else '**no**'} | "
                     f"{row['success']} / {row['episodes']} |")
    lines.append("")
    lines.append(f"inference latency p50 {summary['inference_latency_p50_ms']:.0f} ms, p99 "
                 f"{summary['inference_latency_p99_ms']:.0f} ms; observation-to-command p50 "
                 f"{summary['end_to_end_latency_p50_ms']:.0f} ms, p99 "
                 f"{summary['end_to_end_latency_p99_ms']:.0f} ms (node's rolling window)")
    if (rej := summary.get("commands_rejected_fraction")) is not None:
        lines.append(f"joint commands the sim rejected: {100 * rej:.1f}% (late: a trajectory that "
                     f"ended before it arrived, as JTC rejects it); arm watchdog trips: "
                     f"{summary['watchdog_arm_trips']}")
    return "\n".join(lines)


def plot(outcomes: list[EpisodeOutcome], summary: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    p = summary["progress"]
    ax[0].bar(MILESTONES, [100 * p[m] for m in MILESTONES], color="tab:blue")
    ax[0].set_ylim(0, 100)
    ax[0].set_ylabel("% of episodes")
    ax[0].set_title(f"milestones, {summary['episodes']} episodes "
                    f"(success {100 * summary['success_rate']:.0f}%)")
    colors = ["tab:green" if o.success else "tab:red" for o in outcomes]
    ax[1].bar([str(o.seed) for o in outcomes], [o.sim_time for o in outcomes], color=colors)
    ax[1].set_xlabel("seed (green: success)")
    ax[1].set_ylabel("sim s to success / limit")
    ax[1].tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_outputs(outcomes: list[EpisodeOutcome], out: Path | str) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(outcomes)
    (out / "eval.json").write_text(json.dumps(
        {"summary": summary, "episodes": [asdict(o) for o in outcomes]}, indent=1))
    (out / "eval.md").write_text(table(outcomes, summary) + "\n")
    plot(outcomes, summary, out / "eval.png")
    return summary
