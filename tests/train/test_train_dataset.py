"""Dataset reader on a recording made here through the normal topics; bad recordings skipped."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FRAMES

from xr1_msgs_py.bag.reader import iter_messages
from xr1_msgs_py.bag.writer import BagWriter
from xr1_policy_node.data.dataset import build_arrays, norm_stats
from xr1_policy_node.data.reader import (
    DEFAULT_ROBOT,
    DatasetError,
    ReaderOptions,
    read_demos,
    read_episode,
)
from xr1_policy_node.kinematics.codec import ActionCodec
from xr1_policy_node.kinematics.description import RobotDescription
from xr1_policy_node.train.preset import small_config

DESC = RobotDescription.load(DEFAULT_ROBOT)
CODEC = ActionCodec(DESC)
NOT_REQUIRED = ReaderOptions(require_success=False, min_samples=3)


def _read(path):
    return read_episode(path, DESC, CODEC, NOT_REQUIRED)


def test_samples_are_the_expert_commands_with_views_state_and_masks(tiny_demo):
    path, published, spec = tiny_demo
    ep = _read(path)
    n = len(published)
    assert n == FRAMES and len(ep) == n
    # one of the task's training phrasings (checkpoints/sim_small.yaml), naming the target
    assert ep.instruction == spec.instruction and spec.target in spec.instruction.split()
    for cam in ("ego", "left_wrist", "right_wrist"):
        assert ep.images[cam].shape == (n, 224, 224, 3) and ep.images[cam].dtype == np.uint8
        assert ep.images[cam].std() > 5  # a rendered scene, not a blank frame
    assert ep.actions.shape == (n, 30, 19) and ep.states.shape == (n, 38)
    want = np.stack([a for _, a, _ in published]).astype(np.float32)
    np.testing.assert_array_equal(ep.actions, want)  # exactly what went out on the topic
    np.testing.assert_allclose(ep.stamps, [t for t, _, _ in published], atol=1e-9)
    for i, (_, _, q) in enumerate(published):
        np.testing.assert_allclose(ep.states[i], CODEC.state_vector(q), atol=1e-6)
    assert ep.action_mask.shape == (19,) and ep.action_mask.all()  # layout v1 masks nothing
    # the expert moves one arm towards the target: its EE deltas are not all zero
    assert np.abs(ep.actions[:, :, 0:3]).max() + np.abs(ep.actions[:, :, 7:10]).max() > 1e-3


def test_masked_layout_entries_give_false_mask(tiny_demo):
    import dataclasses

    path, _, _ = tiny_demo
    entries = tuple(dataclasses.replace(e, masked=e.name == "base_twist")
                    for e in DESC.action_layout.entries)
    desc = DESC.with_action_layout(dataclasses.replace(DESC.action_layout, entries=entries))
    ep = read_episode(path, desc, ActionCodec(desc), NOT_REQUIRED)
    assert not ep.action_mask[14:17].any() and ep.action_mask[:14].all() and ep.action_mask[17:].all()


def test_arrays_at_model_input_size_and_norm_stats(tiny_demo):
    path, _, _ = tiny_demo
    demos = read_demos([path.parent], opt=NOT_REQUIRED)
    cfg = small_config(vocab_size=64)
    arrays = build_arrays(demos, cfg)
    assert arrays.images["ego"].shape == (FRAMES, 64, 64, 3)
    norm = norm_stats(arrays.states, arrays.actions)
    assert norm.action_mean.shape == (30, 19) and norm.state_q01.shape == (38,)
    s = norm.normalise_state(arrays.states)
    assert np.all(np.abs(s) <= 1.5)  # 1st/99th percentile -> [-1, 1]; still joints map near 0


def _rewrite(src, dst, keep=lambda topic, t, ns, data: data):
    """Copy a bag message by message; `keep` returns new bytes or None to drop."""
    w = BagWriter(dst)
    try:
        for topic, type_name, ns, data in iter_messages(src):
            out = keep(topic, type_name, ns, data)
            if out is None:
                continue
            if topic not in w.topics:
                w.add_topic(topic, type_name)
            w.write(topic, out, ns)
    finally:
        w.close()
    return dst


def _edit_chunk(edit):
    from rclpy.serialization import deserialize_message, serialize_message
    from xr1_msgs.msg import ActionChunk

    def keep(topic, t, ns, data):
        if topic != "/xr1/action_chunk":
            return data
        msg = deserialize_message(data, ActionChunk)
        edit(msg)
        return serialize_message(msg)
    return keep


def test_bad_recordings_are_skipped_with_reasons(tiny_demo, tmp_path):
    path, _, _ = tiny_demo
    good = _rewrite(path, tmp_path / "good")
    _rewrite(path, tmp_path / "no_chunks", lambda topic, t, ns, d: None if topic == "/xr1/action_chunk" else d)
    _rewrite(path, tmp_path / "layout", _edit_chunk(lambda m: setattr(m, "layout_version", "7")))

    def nan(m):
        m.actions[3] = float("nan")
    _rewrite(path, tmp_path / "nan", _edit_chunk(nan))
    t_mid = None

    def gap(topic, t, ns, d):
        nonlocal t_mid
        if topic == "/camera/ego/image_raw":
            t_mid = t_mid or ns + 0.05e9
            if t_mid < ns < t_mid + 0.6e9:
                return None
        return d
    _rewrite(path, tmp_path / "gap", gap)
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "empty_0.mcap").write_bytes(b"\x89MCAP0\r\n")  # truncated at the magic

    demos = read_demos([tmp_path], opt=NOT_REQUIRED)
    assert [e.path for e in demos.episodes] == [good]
    reasons = {k.rsplit("/", 1)[-1]: v for k, v in demos.skipped.items()}
    assert reasons["no_chunks"].startswith("missing topics") and "/xr1/action_chunk" in reasons["no_chunks"]
    assert reasons["layout"].startswith("mismatched action layout")
    assert reasons["nan"].startswith("NaN")
    assert reasons["gap"].startswith("gap") and "/camera/ego/image_raw" in reasons["gap"]
    assert reasons["empty"].startswith("unreadable")
    report = demos.report()
    assert report["used"] == 1 and report["skipped"] == 5 and report["samples"] == FRAMES


def test_failed_episode_skipped_and_nothing_usable_is_an_error(tiny_demo, tmp_path):
    path, _, _ = tiny_demo
    # the 12-frame episode ends long before the cube is placed: /sim/milestones says so
    with pytest.raises(DatasetError, match="no usable recording.*failed episode"):
        read_demos([path.parent])
    with pytest.raises(DatasetError, match="no recordings"):
        read_demos([tmp_path])


def test_image_side_sets_the_views_size_of_the_preset_and_of_a_checkpoint_init(tmp_path):
    """--image-side 128: 16 tokens per view instead of 4. A checkpoint init is copied with its
    config's sizes changed and its weights untouched; without the flag it keeps its own."""
    import json
    from pathlib import Path

    from xr1_policy_node.data.dataset import input_size
    from xr1_policy_node.model.checkpoint import load_config
    from xr1_policy_node.train.__main__ import _config_for
    from xr1_policy_node.train.preset import small_config

    assert input_size(small_config(), 224, 224) == (64, 64)
    cfg, _ = _config_for("xr1-small", 0, tmp_path, image_side=128)
    assert input_size(cfg, 224, 224) == (128, 128)

    committed = Path(__file__).resolve().parents[2] / "checkpoints" / "xr1-small"
    cfg, make_init = _config_for(str(committed), 0, tmp_path / "run", image_side=128)
    assert input_size(cfg, 224, 224) == (128, 128)
    init = make_init(None)
    assert init == tmp_path / "run" / "init"
    assert input_size(load_config(init), 224, 224) == (128, 128)
    assert (init / "model.safetensors").read_bytes() == (committed / "model.safetensors").read_bytes()
    mine, theirs = (json.loads((d / "config.json").read_text())["config"] for d in (init, committed))
    assert {k for k in mine if mine[k] != theirs[k]} == {"max_pixels"}  # min_pixels 1024 fits
    assert input_size(load_config(committed), 224, 224) == (64, 64)  # the source is untouched
    cfg, make_init = _config_for(str(committed), 0, tmp_path / "plain")
    assert input_size(cfg, 224, 224) == (64, 64) and make_init(None) == committed
    with pytest.raises(SystemExit, match="multiple of 32"):
        _config_for(str(committed), 0, tmp_path, image_side=100)


def test_small_preset_draws_its_vlm_weights_at_the_scale_of_its_width():
    """Width 64: std 1/8, not Hugging Face's 0.02 (at which the VLM from scratch sat at chance on
    the first-frame arm choice). The init, saved and reloaded, keeps it."""
    import torch

    from xr1_policy_node.model.modeling import XR1Model
    from xr1_policy_node.train.preset import small_config

    torch.manual_seed(0)
    model = XR1Model(small_config())
    q = model.model.language_model.layers[0].self_attn.q_proj.weight
    qkv = model.model.visual.blocks[0].attn.qkv.weight
    for w in (q, qkv):
        assert abs(float(w.detach().std()) - 0.125) < 0.01
    assert XR1Model(type(small_config()).from_dict(small_config().to_dict())).model.config \
        .text_config.initializer_range == 0.125


def test_all_targets_records_each_scene_once_per_cube(tmp_path):
    """--all-targets: one scene, both cubes named in turn; only the instruction differs."""
    from conftest import SIM_SMALL

    from sim_bridge.config import load_config
    from xr1_policy_node.sim_loop.record import DemoOptions, record_demos

    results = record_demos(load_config(SIM_SMALL), [7], tmp_path, DemoOptions(max_frames=3),
                           progress=False, all_targets=True)
    assert sorted(r.target for r in results) == ["green", "red"]
    eps = {r.target: _read(tmp_path / f"demo_000007_{r.target}") for r in results}
    for colour, ep in eps.items():
        assert ep.instruction == f"put the {colour} cube in the bin"
    for cam in ("ego", "left_wrist", "right_wrist"):  # the same scene at the first frame
        diff = np.abs(eps["red"].images[cam][0].astype(int) - eps["green"].images[cam][0])
        assert diff.max() <= 2 and (diff > 0).mean() < 1e-3, cam  # (a few pixels' rounding)
    assert not np.array_equal(eps["red"].actions[0], eps["green"].actions[0])  # other cube, other plan
    again = record_demos(load_config(SIM_SMALL), [7], tmp_path, DemoOptions(max_frames=3),
                         progress=False, all_targets=True)
    assert again == []  # resumable: bags that exist are kept


def test_a_stopped_recording_leaves_no_half_bag_to_keep(tmp_path):
    """Bags are written beside the output and moved in once closed; what a stopped run left
    there is recorded again, not kept."""
    from conftest import SIM_SMALL

    from sim_bridge.config import load_config
    from xr1_policy_node.sim_loop.record import DemoOptions, record_demos

    out = tmp_path / "demos"
    stale = tmp_path / "demos.partial" / "demo_000008"
    stale.mkdir(parents=True)
    (stale / "demo_000008_0.mcap").write_bytes(b"half a bag")
    [r] = record_demos(load_config(SIM_SMALL), [8], out, DemoOptions(max_frames=3), progress=False)
    assert r.path == out / "demo_000008" and sorted(p.name for p in out.iterdir()) == ["demo_000008"]
    assert not stale.exists() and len(_read(r.path)) >= 1  # the stale half gone, the new bag whole


def test_a_cache_is_built_episode_by_episode_and_read_lazily(tiny_demo, tmp_path):
    from xr1_policy_node.data.dataset import arrays_from_bags, load_cache

    bag, _, _ = tiny_demo
    cfg = small_config()
    opt = ReaderOptions(require_success=False, min_samples=3)
    mem, _ = arrays_from_bags([bag], cfg, opt)
    disk, skipped = arrays_from_bags([bag], cfg, opt, cache=tmp_path / "cache", cache_meta={"key": 1})
    assert isinstance(disk.images["ego"], np.memmap) and not skipped
    for cam in mem.images:
        np.testing.assert_array_equal(disk.images[cam], mem.images[cam])
    np.testing.assert_array_equal(disk.states, mem.states)
    np.testing.assert_array_equal(disk.actions, mem.actions)
    np.testing.assert_array_equal(disk.action_mask, mem.action_mask)
    assert load_cache(tmp_path / "cache")[1] == {"key": 1, "skipped": {}}
    raw = tmp_path / "cache" / "images_ego.raw"
    raw.write_bytes(raw.read_bytes()[:-10])
    with pytest.raises(DatasetError, match="images_ego.raw: missing or truncated"):
        load_cache(tmp_path / "cache")
