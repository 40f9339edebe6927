"""The first-frame choice bench runs both readouts on a real (tiny) recording and probes."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def first_frame_cache(tiny_demo, tmp_path_factory):
    from xr1_policy_node.data.dataset import arrays_from_bags, save_cache
    from xr1_policy_node.data.reader import ReaderOptions
    from xr1_policy_node.train.first_frame_bench import bench_config

    bag, _, spec = tiny_demo
    arrays, _ = arrays_from_bags([bag], bench_config(), ReaderOptions(require_success=False,
                                                                     min_samples=1))
    return str(save_cache(arrays, tmp_path_factory.mktemp("cache"))), str(bag), spec


@pytest.mark.parametrize("readout", ["flow", "classify"])
def test_bench_trains_and_probes_the_first_frame(first_frame_cache, readout):
    from xr1_policy_node.train.first_frame_bench import Bench, bench_config

    cache, bag, _ = first_frame_cache
    bench = Bench(bench_config(init_std=0.05), cache, [bag], readout, batch_size=2)
    before = [p.detach().clone() for p in bench.model.model.parameters()]
    recs = list(bench.train(steps=2, probe_every=1))
    assert [r["step"] for r in recs] == [1, 2]
    for r in recs:
        ok, n = r["train_first_frames"]
        assert n == 1 and ok in (0, 1)  # one episode: one first frame
        assert r["unseen_first_frames"][1] == 1
    moved = any(not (a == b).all() for a, b in zip(before, bench.model.model.parameters(), strict=True))
    assert moved, "two steps left the VLM unchanged"


def test_bench_config_changes_only_what_it_is_asked_to():
    from xr1_policy_node.train.first_frame_bench import bench_config
    from xr1_policy_node.train.preset import small_config

    assert bench_config().to_dict() == small_config().to_dict()
    wide = bench_config(vlm_width=128, rope_theta=1e4)
    assert wide.vlm["text_config"]["hidden_size"] == 128 and wide.dit.hidden_size == 128
    assert wide.vlm["text_config"]["rope_parameters"]["rope_theta"] == 1e4


def test_bad_readout_and_a_cache_of_another_size_are_refused(first_frame_cache):
    from xr1_policy_node.train.first_frame_bench import Bench, bench_config

    cache, _, _ = first_frame_cache
    with pytest.raises(ValueError, match="readout"):
        Bench(bench_config(), cache, None, "nope")
    with pytest.raises(ValueError, match="build the cache at that size"):
        Bench(bench_config(image_side=128), cache, None, "flow")


def test_the_vision_label_counts_only_clearly_red_pixels():
    import numpy as np

    from xr1_policy_node.data.view_questions import colour_pixels

    im = np.full((8, 8, 3), (230, 180, 140), np.uint8)  # the table's tan
    assert colour_pixels(im, "red") == 0
    im[2:4, 5:7] = (220, 40, 40)
    im[0, 0] = (40, 220, 40)  # green is not red
    assert colour_pixels(im, "red") == 4


def test_vision_label_and_blanked_views(first_frame_cache):
    import numpy as np

    from xr1_policy_node.data.view_questions import colour_pixels
    from xr1_policy_node.train.first_frame_bench import Bench, bench_config

    cache, _, _ = first_frame_cache
    bench = Bench(bench_config(), cache, None, "classify", batch_size=2,
                  label="red-in-left-wrist", blank=("ego",))
    idx = np.array([0])
    batch = bench._batch(bench.data, idx)
    assert not batch.observations[0].images["ego"].any()
    assert batch.observations[0].images["left_wrist"].any()  # the others are untouched
    want = colour_pixels(bench.data.images["left_wrist"][0], "red") > 0
    assert bench._left(bench.data, idx).tolist() == [want]
    recs = list(bench.train(steps=1, probe_every=1))
    assert recs[0]["train_first_frames"][1] == 1
    aux = Bench(bench_config(), cache, None, "classify", batch_size=2, aux="red-in-left-wrist")
    head = aux.aux_head.weight.detach().clone()
    rec = next(aux.train(steps=1, probe_every=1))
    assert rec["aux_ce"] > 0 and not (aux.aux_head.weight == head).all()  # the aux head trains
    with pytest.raises(ValueError, match="classify only"):
        Bench(bench_config(), cache, None, "flow", label="red-in-left-wrist")
    with pytest.raises(ValueError, match="classify only"):
        Bench(bench_config(), cache, None, "flow", aux="red-in-left-wrist")
    with pytest.raises(ValueError, match="unknown views"):
        Bench(bench_config(), cache, None, "classify", blank=("top",))


def test_bench_scores_the_named_cube_on_scenes_recorded_once_per_cube(first_frame_cache,
                                                                       tmp_path):
    """With --all-targets bags as the unseen set, the flow readout says per scene whether the
    first chunk heads for the named cube (both colours of one scene: one pair, two frames)."""
    from conftest import SIM_SMALL

    from sim_bridge.config import load_config
    from xr1_policy_node.sim_loop.record import DemoOptions, record_demos
    from xr1_policy_node.train.first_frame_bench import Bench, bench_config

    record_demos(load_config(SIM_SMALL), [7], tmp_path, DemoOptions(max_frames=1),
                 progress=False, all_targets=True)
    pairs = sorted(str(p) for p in tmp_path.glob("demo_000007_*"))
    assert len(pairs) == 2
    cache, _, _ = first_frame_cache
    bench = Bench(bench_config(init_std=0.05, view_qa=1.0), cache, pairs, "flow", batch_size=2,
                  where=0.5)
    [rec] = list(bench.train(steps=1, probe_every=1))
    assert rec["unseen_first_frames"][1] == 2
    named = {k: v for k, v in rec.items() if k.startswith("unseen_named_cube_")}
    assert len(named) == 1, rec  # the scene's two cubes lie on one side or on both
    [(nearer, n)] = named.values()
    assert n == 2 and 0 <= nearer <= 2
