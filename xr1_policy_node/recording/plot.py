"""Turn a recording into PNG plots and a one-page summary (what `... recording plot` runs).

Reads any recording the inspector can read (truncated ones too, up to where they are readable),
deserialising with rosbags from the schemas embedded in the file. Writes into `out`:
  latency.png    histograms per stage (chunk inference samples; status p50/p99 per stage)
  joints.png     measured joint positions, commanded positions, chunk arrivals and clamps
  ee_paths.png   left/right EE paths in the base frame (when the kinematics can load the robot)
  summary.png    one page: counts, timings, faults, last ego frame, small plots
  summary.md     the same facts as text
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: files only
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402
from tqdm import tqdm  # noqa: E402

from xr1_msgs_py import topics  # noqa: E402
from xr1_msgs_py.bag.reader import InspectReport, _Walk, mcap_file  # noqa: E402
from xr1_msgs_py.bag.schema import SEPARATOR, normalise_type  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_ROBOT = REPO_ROOT / "config" / "robots" / "xr1_bimanual" / "robot.yaml"
STATUS, CHUNK, JOINTS = "/" + topics.STATUS, "/" + topics.ACTION_CHUNK, "/" + topics.JOINT_STATES
COMMAND, EGO = "/" + topics.JOINT_TRAJECTORY, "/" + topics.CAMERA_EGO


@dataclass
class Episode:
    """What the plots need, pulled out of the messages (times in s from the first message)."""

    report: InspectReport
    t0: int = 0
    joint_names: list[str] = field(default_factory=list)
    joint_t: list[float] = field(default_factory=list)
    joint_q: list[np.ndarray] = field(default_factory=list)
    command: dict[str, list[tuple[float, float]]] = field(default_factory=lambda: defaultdict(list))
    chunk_t: list[float] = field(default_factory=list)
    chunk_latency: list[float] = field(default_factory=list)
    chunk_age: list[float] = field(default_factory=list)  # arrival log time - observation stamp
    status_t: list[float] = field(default_factory=list)
    status: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    clamp_t: list[float] = field(default_factory=list)
    faults: set[str] = field(default_factory=set)
    modes: set[str] = field(default_factory=set)
    instructions: list[str] = field(default_factory=list)
    last_ego: np.ndarray | None = None


def _register(store, name: str, text: str, done: set[str]) -> None:
    """Register the types of one ros2msg schema (top type + its MSG: sections)."""
    sections = text.split(SEPARATOR + "\n")
    types = {}
    for i, section in enumerate(sections):
        if i == 0:
            typ, body = name, section
        else:
            head, _, body = section.partition("\n")
            typ = normalise_type(head.removeprefix("MSG: ").strip())
        if typ not in done and typ not in store.types:
            types.update(get_types_from_msg(body, typ))
            done.add(typ)
    store.register(types)


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def load_episode(bag: str | Path, progress: bool = True) -> Episode:
    file = mcap_file(bag)
    report = InspectReport(path=file)
    store = get_typestore(Stores.EMPTY)
    done: set[str] = set()
    ep = Episode(report)
    last_clamps = None
    walk = _Walk(file, report)
    bar = tqdm(walk.run(), desc=f"reading {file.name}", unit="msg", disable=not progress)
    for channel, schema, message in bar:
        if schema is None:
            continue
        if schema.name not in done:
            _register(store, schema.name, schema.data.decode(), done)
        if not ep.t0:
            ep.t0 = message.log_time
        t = (message.log_time - ep.t0) / 1e9
        topic = channel.topic
        if topic not in (STATUS, CHUNK, JOINTS, COMMAND, EGO, "/instruction"):
            continue
        msg = store.deserialize_cdr(message.data, schema.name)
        if topic == JOINTS:
            if not ep.joint_names:
                ep.joint_names = list(msg.name)
            if list(msg.name) == ep.joint_names:
                ep.joint_t.append(t)
                ep.joint_q.append(np.asarray(msg.position, dtype=float))
        elif topic == COMMAND and len(msg.points):
            for name, q in zip(msg.joint_names, msg.points[0].positions, strict=False):
                ep.command[name].append((t, float(q)))
        elif topic == CHUNK:
            ep.chunk_t.append(t)
            ep.chunk_latency.append(float(msg.inference_latency))
            ep.chunk_age.append((message.log_time - _stamp_ns(msg.header)) / 1e9)
        elif topic == STATUS:
            ep.status_t.append(t)
            for stage in ("preprocess", "inference", "end_to_end"):
                for q in ("p50", "p99"):
                    ep.status[f"{stage}_{q}"].append(float(getattr(msg, f"{stage}_latency_{q}")))
            if last_clamps is not None and msg.clamps_total > last_clamps:
                ep.clamp_t.append(t)
            last_clamps = int(msg.clamps_total)
            ep.faults.update(msg.faults)
            ep.modes.add(str(msg.mode_name))
        elif topic == EGO and msg.encoding in ("rgb8", "bgr8"):
            img = np.frombuffer(bytes(msg.data), np.uint8)
            if img.size == msg.height * msg.step:
                img = img.reshape(msg.height, msg.step)[:, : msg.width * 3].reshape(
                    msg.height, msg.width, 3)
                ep.last_ego = img[..., ::-1] if msg.encoding == "bgr8" else img
        elif topic == "/instruction" and (not ep.instructions or ep.instructions[-1] != msg.data):
            ep.instructions.append(str(msg.data))
    return ep


def _finite(values) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    return a[np.isfinite(a)]


def plot_latency(ep: Episode, path: Path) -> Path:
    fig, (ax_h, ax_t) = plt.subplots(1, 2, figsize=(12, 4.5))
    stages = {"chunk inference (samples)": ep.chunk_latency,
              "chunk age at arrival (samples)": ep.chunk_age}
    for stage in ("preprocess", "inference", "end_to_end"):
        stages[f"{stage} p50 (status)"] = ep.status.get(f"{stage}_p50", [])
    for label, values in stages.items():
        v = _finite(values) * 1e3
        if v.size:
            ax_h.hist(v, bins=30, alpha=0.55, label=f"{label}: median {np.median(v):.1f} ms")
    ax_h.set(xlabel="latency [ms]", ylabel="count", title="latency per stage")
    ax_h.legend(fontsize=7)
    for stage in ("preprocess", "inference", "end_to_end"):
        for q, style in (("p50", "-"), ("p99", ":")):
            v = np.asarray(ep.status.get(f"{stage}_{q}", []), dtype=float) * 1e3
            if v.size and np.isfinite(v).any():
                ax_t.plot(ep.status_t, v, style, label=f"{stage} {q}")
    ax_t.set(xlabel="time [s]", ylabel="latency [ms]", title="/xr1/status percentiles")
    if ax_t.get_legend_handles_labels()[0]:
        ax_t.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _moving_joints(ep: Episode, limit: int = 12) -> list[int]:
    if not ep.joint_q:
        return []
    q = np.stack(ep.joint_q)
    span = q.max(axis=0) - q.min(axis=0)
    order = [int(i) for i in np.argsort(-span) if span[i] > 1e-6]
    return sorted(order[:limit]) or list(range(min(limit, q.shape[1])))


def plot_joints(ep: Episode, path: Path) -> Path:
    idx = _moving_joints(ep)
    rows = max(1, (len(idx) + 2) // 3)
    fig, axes = plt.subplots(rows, 3, figsize=(13, 2.4 * rows), squeeze=False, sharex=True)
    q = np.stack(ep.joint_q) if ep.joint_q else np.zeros((0, 0))
    for ax, i in zip(axes.flat, idx, strict=False):
        name = ep.joint_names[i]
        ax.plot(ep.joint_t, q[:, i], lw=1.2, label="measured")
        if ep.command.get(name):
            ct, cq = zip(*ep.command[name], strict=True)
            ax.plot(ct, cq, lw=0.8, ls="--", label="commanded")
        for t in ep.chunk_t:
            ax.axvline(t, color="0.8", lw=0.5, zorder=0)
        for t in ep.clamp_t:
            ax.axvline(t, color="red", lw=0.9, alpha=0.7)
        ax.set_title(name, fontsize=9)
    for ax in list(axes.flat)[len(idx):]:
        ax.axis("off")
    if idx:
        axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"joint positions (grey: {len(ep.chunk_t)} chunk arrivals, red: "
                 f"{len(ep.clamp_t)} clamp events)", fontsize=10)
    fig.supxlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def ee_paths(ep: Episode, robot_yaml: Path) -> dict[str, np.ndarray]:
    """arm -> (T, 3) EE positions in the base frame (needs the kinematics package)."""
    from xr1_policy_node.kinematics import RobotDescription
    from xr1_policy_node.kinematics.robot_model import RobotModel

    desc = RobotDescription.load(robot_yaml)
    model = RobotModel(desc)
    cols = {name: i for i, name in enumerate(ep.joint_names)}
    out: dict[str, list[np.ndarray]] = defaultdict(list)
    step = max(1, len(ep.joint_q) // 600)  # a few hundred points draw the path
    for q_msg in ep.joint_q[::step]:
        q = np.array(desc.home, dtype=float)
        for j, name in enumerate(desc.joint_order):
            if name in cols:
                q[j] = q_msg[cols[name]]
        for arm, pose in model.ee_poses(q).items():
            out[arm].append(pose[:3, 3])
    return {arm: np.stack(v) for arm, v in out.items()}


def plot_ee(paths: dict[str, np.ndarray], path: Path) -> Path:
    fig, (ax_xy, ax_xz) = plt.subplots(1, 2, figsize=(10, 4.5))
    for arm, p in paths.items():
        for ax, (a, b) in ((ax_xy, (0, 1)), (ax_xz, (0, 2))):
            ax.plot(p[:, a], p[:, b], label=arm)
            ax.plot(p[0, a], p[0, b], "o", ms=4)
    ax_xy.set(xlabel="x [m]", ylabel="y [m]", title="EE paths, top view (base frame)")
    ax_xz.set(xlabel="x [m]", ylabel="z [m]", title="side view")
    for ax in (ax_xy, ax_xz):
        ax.axis("equal")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def summary_lines(ep: Episode, notes: list[str]) -> list[str]:
    r = ep.report
    duration = (r.last_ns - r.first_ns) / 1e9 if r.first_ns is not None else 0.0
    lat = _finite(ep.chunk_latency) * 1e3
    lines = [f"recording: {r.path.name} ({'complete' if r.summary else 'not closed'})",
             f"duration: {duration:.2f} s, {r.message_count} messages, {r.chunks} chunks"]
    if r.error:
        lines.append(f"read stopped: {r.error}")
    lines.append(f"action chunks: {len(ep.chunk_t)}"
                 + (f", inference median {np.median(lat):.1f} ms, max {lat.max():.1f} ms"
                    if lat.size else ""))
    lines.append(f"clamp events: {len(ep.clamp_t)}; modes: {', '.join(sorted(ep.modes)) or '-'}")
    lines.append(f"faults: {', '.join(sorted(ep.faults)) or 'none'}")
    if ep.instructions:
        lines.append(f"instruction: {ep.instructions[-1]!r}")
    lines += [f"{topic}: {count}" for topic, count in sorted(r.messages.items())]
    return lines + notes


def plot_summary(ep: Episode, images: list[Path], lines: list[str], path: Path) -> Path:
    fig = plt.figure(figsize=(13, 9))
    grid = fig.add_gridspec(2, 2)
    ax_text = fig.add_subplot(grid[0, 0])
    ax_text.axis("off")
    ax_text.text(0, 1, "\n".join(lines), va="top", family="monospace", fontsize=7.5)
    tiles = ([ep.last_ego] if ep.last_ego is not None else []) + [
        plt.imread(p) for p in images]
    titles = (["last ego frame"] if ep.last_ego is not None else []) + [p.stem for p in images]
    for k, (img, title) in enumerate(zip(tiles[:3], titles[:3], strict=True)):
        ax = fig.add_subplot(grid[(k + 1) // 2, (k + 1) % 2])
        ax.imshow(img)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_recording(bag: str | Path, out: str | Path, robot_yaml: str | Path | None = None,
                   progress: bool = True) -> list[Path]:
    """Write the plots of `bag` into `out`; returns the files written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ep = load_episode(bag, progress=progress)
    written = [plot_latency(ep, out / "latency.png"), plot_joints(ep, out / "joints.png")]
    notes: list[str] = []
    robot = Path(robot_yaml) if robot_yaml else DEFAULT_ROBOT
    if ep.joint_q and robot.is_file():
        try:
            written.append(plot_ee(ee_paths(ep, robot), out / "ee_paths.png"))
        except (ImportError, ValueError, KeyError, OSError) as exc:
            notes.append(f"EE paths skipped: {type(exc).__name__}: {exc}")
    else:
        notes.append("EE paths skipped: " + ("no joint states" if not ep.joint_q
                                              else f"no robot description at {robot}"))
    lines = summary_lines(ep, notes)
    written.append(plot_summary(ep, list(written), lines, out / "summary.png"))
    md = out / "summary.md"
    md.write_text("# Recording summary\n\n" + "\n".join(f"- {line}" for line in lines) + "\n\n"
                  + "\n".join(f"![{p.stem}]({p.name})" for p in written) + "\n")
    written.append(md)
    return written
