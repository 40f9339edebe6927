"""LeRobotDataset v3.0 both ways (data/lerobot_format.py): recordings exported, read back and
trained on; the labels derived from observation.state equal those derived from the bag."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import FRAMES
from PIL import Image
from test_derived_labels import MAP, SIM_MAP, _strip_chunks

from xr1_policy_node.data.__main__ import main as data_main
from xr1_policy_node.data.lerobot_format import _stats, _uint8_stats, read_info
from xr1_policy_node.data.mapped_reader import read_mapped_episode
from xr1_policy_node.data.reader import DEFAULT_ROBOT, DatasetError, ReaderOptions, read_demos
from xr1_policy_node.kinematics.codec import ActionCodec
from xr1_policy_node.kinematics.description import RobotDescription

DESC = RobotDescription.load(DEFAULT_ROBOT)
CODEC = ActionCodec(DESC)


@pytest.fixture(scope="module")
def exported(tiny_demo, tmp_path_factory):
    bag, _, spec = tiny_demo
    root = tmp_path_factory.mktemp("lerobot")
    # through the sim map: the bag has /odom, so the dataset has observation.base_twist
    assert data_main(["export", str(bag), "--lerobot", str(root / "ds"), "--include-failed",
                      "--topic-map", str(SIM_MAP)]) == 0
    return bag, spec, root / "ds"


def test_the_export_is_the_documented_v3_layout(exported):
    import pandas as pd
    import pyarrow.parquet as pq

    _, spec, ds = exported
    info = read_info(ds)
    assert info["codebase_version"] == "v3.0" and info["fps"] == 15
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (1, FRAMES, 1)
    feats = info["features"]
    assert feats["observation.state"]["names"] == list(DESC.joint_order)
    assert feats["observation.images.ego"] == {"dtype": "image", "shape": [224, 224, 3],
                                               "names": ["height", "width", "channels"]}
    assert feats["observation.base_twist"]["shape"] == [3]  # vx, vy, wz from the bag's /odom
    table = pq.read_table(ds / "data/chunk-000/file-000.parquet")
    assert set(table.column_names) == set(feats)
    assert table.num_rows == FRAMES and table["index"].to_pylist() == list(range(FRAMES))
    tasks = pd.read_parquet(ds / "meta/tasks.parquet")
    assert list(tasks.index) == [spec.instruction] and list(tasks["task_index"]) == [0]
    [ep] = pq.read_table(ds / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert (ep["length"], ep["dataset_from_index"], ep["dataset_to_index"]) == (FRAMES, 0, FRAMES)
    stats = json.loads((ds / "meta/stats.json").read_text())
    assert np.array(stats["observation.images.ego"]["mean"]).shape == (3, 1, 1)
    # the image stats, kept as value counts while writing, are those of the sampled pixels
    pixels = np.concatenate([np.asarray(Image.open(io.BytesIO(cell["bytes"])))[::8, ::8].reshape(-1, 3)
                             for cell in table["observation.images.ego"].to_pylist()])
    for key, want in _stats(pixels / 255.0).items():
        np.testing.assert_allclose(np.ravel(stats["observation.images.ego"][key]), want, rtol=1e-9)
    assert len(stats["observation.state"]["q99"]) == len(DESC.joint_order)
    # the action is the next frame's joint positions, the last frame's its own
    state = np.array(table["observation.state"].to_pylist())
    np.testing.assert_array_equal(np.array(table["action"].to_pylist())[:-1], state[1:])


@pytest.mark.parametrize("n", [1, 2, 9, 4096])
def test_image_stats_from_value_counts_equal_those_over_the_pixels(n):
    rng = np.random.default_rng(n)
    pixels = rng.integers(0, 256, (n, 3), dtype=np.uint8)
    pixels[:, 1] = 77  # one channel a single value
    counts = np.stack([np.bincount(pixels[:, c], minlength=256) for c in range(3)])
    got = _uint8_stats(counts)
    for key, want in _stats(pixels / 255.0).items():
        np.testing.assert_allclose(got[key], want, rtol=1e-12, atol=1e-12, err_msg=key)  # numpy rounds; counts do not


def test_episodes_stream_into_row_groups_and_files_roll_over(exported, tmp_path, monkeypatch):
    """The writer holds one episode at a time: each is a row group of its own, and past
    DATA_FILE_MB the next episode begins a new data file; every episode reads back whole."""
    import pyarrow.parquet as pq

    from xr1_policy_node.data import lerobot_format as lf

    _, spec, ds = exported
    [one] = [s for _, s, _ in lf.read_dataset(ds, ("ego", "left_wrist", "right_wrist"))]
    monkeypatch.setattr(lf, "DATA_FILE_MB", 1e-6)  # every episode past the limit
    with lf.DatasetWriter(tmp_path / "multi", list(DESC.joint_order)) as w:
        for _ in range(3):
            w.add(one)
        info = w.close()
    files = sorted((tmp_path / "multi/data/chunk-000").glob("*.parquet"))
    assert [f.name for f in files] == ["file-000.parquet", "file-001.parquet", "file-002.parquet"]
    assert [pq.ParquetFile(f).metadata.num_row_groups for f in files] == [1, 1, 1]
    assert info["total_episodes"] == 3 and info["total_frames"] == 3 * FRAMES
    back = [s for _, s, _ in lf.read_dataset(tmp_path / "multi", ("ego",))]
    assert len(back) == 3
    for s in back:
        np.testing.assert_array_equal(s.joint_positions, one.joint_positions)
        np.testing.assert_array_equal(s.images["ego"], one.images["ego"])
    with pytest.raises(lf.LeRobotFormatError, match="exists and is not empty"):
        lf.DatasetWriter(tmp_path / "multi", list(DESC.joint_order))


def test_read_back_it_gives_the_bags_samples_and_labels(exported, tmp_path):
    bag, spec, ds = exported
    [e] = read_demos([ds], DEFAULT_ROBOT, ReaderOptions(require_success=False)).episodes
    ref = read_mapped_episode(_strip_chunks(bag, tmp_path / "plain"), DESC, CODEC, MAP)
    assert e.instruction == ref.instruction == spec.instruction and len(e) == len(ref) == FRAMES
    for view in ref.images:  # PNG in the parquet: the bag's pixels
        np.testing.assert_array_equal(e.images[view], ref.images[view])
    # joint positions stored as recorded (float64): the same states; the labels to the rounding
    # of LeRobot's float32 timestamps (the action times come from them)
    np.testing.assert_array_equal(e.states, ref.states)
    np.testing.assert_allclose(e.actions, ref.actions, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(e.stamps - e.stamps[0], ref.stamps - ref.stamps[0], atol=1e-6)
    # with --topic-map, its label rules apply to the dataset too: every opening under 1 m (all
    # of them) labelled the 0.03 m close
    rules = tmp_path / "rules.yaml"
    rules.write_text(SIM_MAP.read_text() + "labels: {grasp_below: 1.0, grasp_command: 0.03}\n")
    [g] = read_demos([ds], DEFAULT_ROBOT, ReaderOptions(require_success=False, topic_map=str(rules))).episodes
    np.testing.assert_array_equal(g.states, e.states)
    for i in (0, len(g) - 1):
        plain, ruled = CODEC.decode(e.actions[i], e.reference_q[i]), CODEC.decode(g.actions[i], g.reference_q[i])
        for arm in DESC.arms:
            assert np.abs(plain.gripper[arm] - 0.03).min() > 0.01  # as recorded: open
            np.testing.assert_allclose(ruled.gripper[arm], 0.03, atol=1e-6)


def test_training_from_the_export_loses_alike_to_training_from_the_bag(exported, tmp_path):
    """A LeRobot directory trains and exports a policy. With the same samples, seed and init,
    training from the export and from the bag it came from (labels derived through the sim's
    map) give the same losses, to the float32 rounding of the dataset's timestamps (the labels'
    only difference, as above). 20 steps here; issue 35's note shows 100 on 240 demos."""
    from xr1_policy_node.model import Policy
    from xr1_policy_node.train.__main__ import main
    from xr1_policy_node.train.preset import init_small_checkpoint

    bag, spec, ds = exported
    plain = _strip_chunks(bag, tmp_path / "bags" / "plain")
    init = init_small_checkpoint(tmp_path / "init", seed=1, instructions=[spec.instruction])
    common = ["--init", str(init), "--steps", "20", "--batch-size", "2", "--val-episodes", "0",
              "--seed", "0", "--ckpt-every", "20", "--include-failed"]
    assert main(["--data", str(plain), "--topic-map", str(SIM_MAP), "--out", str(tmp_path / "bag"),
                 *common]) == 0
    assert main(["--data", str(ds), "--out", str(tmp_path / "lerobot"), *common,
                 "--export", str(tmp_path / "policy")]) == 0
    assert Policy.from_checkpoint(tmp_path / "policy").cfg.chunk_size == 30
    runs = [json.loads((tmp_path / run / "history.json").read_text()) for run in ("bag", "lerobot")]
    assert [len(r) for r in runs] == [20, 20]
    losses = np.array([[rec["total"] for rec in r] for r in runs])
    assert np.all(np.isfinite(losses)) and np.ptp(losses[0]) > 0  # batches differ step to step
    np.testing.assert_allclose(losses[1], losses[0], rtol=1e-3)


def test_bad_datasets_are_refused_or_skipped_with_reasons(exported, tmp_path, capsys):
    import shutil

    _, _, ds = exported
    broken = tmp_path / "broken"
    shutil.copytree(ds, broken)
    data = broken / "data/chunk-000/file-000.parquet"
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 3])  # a truncated parquet file
    with pytest.raises(DatasetError) as err:
        read_demos([broken], DEFAULT_ROBOT)
    assert "unreadable: file-000.parquet" in str(err.value) and len(str(err.value).splitlines()) == 1
    old = tmp_path / "old"
    shutil.copytree(ds, old)
    info = json.loads((old / "meta/info.json").read_text())
    (old / "meta/info.json").write_text(json.dumps({**info, "codebase_version": "v2.1"}))
    demos = read_demos([ds, old], DEFAULT_ROBOT, ReaderOptions(require_success=False))
    assert len(demos.episodes) == 1
    assert any("codebase_version 'v2.1'" in why for why in demos.skipped.values())
    # export refuses a non-empty target, in one line
    assert data_main(["export", str(ds), "--lerobot", str(ds)]) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    assert Path(ds / "meta/info.json").is_file()  # and left it as it was


FIXTURE = Path(__file__).resolve().parents[1] / "fixtures/lerobot_v30_video"


def test_a_dataset_written_by_lerobots_own_writer_trains_here():
    """tests/fixtures/lerobot_v30_video was written once by lerobot 0.4.4's LeRobotDataset.create /
    add_frame / save_episode / finalize (two episodes of 12 frames, our robot's joint names,
    three 64 x 64 AV1 video features, two tasks): its layout, its video chunk and each
    episode's from_timestamp are read here without lerobot."""
    import av

    demos = read_demos([FIXTURE], DEFAULT_ROBOT, ReaderOptions(require_success=False))
    assert [len(e) for e in demos.episodes] == [12, 12]
    assert [e.instruction for e in demos.episodes] == ["pick up the green cube and drop it in the bin",
                                                      "put the red cube in the bin"]
    with av.open(str(FIXTURE / "videos/observation.images.ego/chunk-000/file-000.mp4")) as c:
        frames = np.stack([f.to_ndarray(format="rgb24") for f in c.decode(video=0)])
    assert frames.shape == (24, 64, 64, 3)
    # the second episode starts 12 frames into the chunk's video (its from_timestamp)
    np.testing.assert_array_equal(demos.episodes[0].images["ego"], frames[:12])
    np.testing.assert_array_equal(demos.episodes[1].images["ego"], frames[12:])
    for e in demos.episodes:
        assert e.actions.shape == (12, 30, CODEC.layout.dim) and np.all(np.isfinite(e.actions))
