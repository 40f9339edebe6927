"""The official XR-1 prompt template and Qwen3-VL image sizing."""

from __future__ import annotations

import numpy as np

from xr1_policy_node.model import get_preset
from xr1_policy_node.model.prompt import Preprocessor

from .conftest import make_obs

EXPECTED = (
    "<|im_start|>user\nThe following observations are captured from multiple views.\n"
    "# Ego View\n<|vision_start|>{img}<|vision_end|>\n"
    "# Left-Wrist View\n<|vision_start|>{img}<|vision_end|>\n"
    "# Right-Wrist View\n<|vision_start|>{img}<|vision_end|>\n"
    "Generate robot actions for the task:\npick up the red cube /no_cot<|im_end|>\n"
    "<|im_start|>assistant\n<cot></cot><|im_end|>\n"
)


def test_prompt_text_and_special_ids(pre, cfg, tokenizer):
    obs = make_obs(cfg, 0)
    inputs = pre.batch([(obs.images, "pick up the red cube")])
    ids = inputs.input_ids[0].tolist()
    assert tokenizer.decode(ids) == EXPECTED.format(img="<|image_pad|>" * 49)
    assert ids.count(151655) == 3 * 49 and ids.count(151652) == 3 and ids[0] == 151644
    assert inputs.image_grid_thw.tolist() == [[1, 14, 14]] * 3  # 224 px / 16 px patches
    assert int(inputs.mm_token_type_ids.sum()) == 3 * 49
    # the same text tokenised in one go gives the same ids (segment-wise tokenising is exact)
    whole = tokenizer(EXPECTED.format(img="<|image_pad|>" * 49), add_special_tokens=False)["input_ids"]
    assert whole == ids


def test_image_sizing_multiple_of_32_within_max_pixels(tokenizer):
    cfg = get_preset("xr1-5b")
    assert cfg.max_pixels == 160_000
    pre = Preprocessor(cfg, tokenizer)
    for h, w in ((480, 640), (720, 1280), (224, 224), (100, 60)):
        obs = {c: np.zeros((h, w, 3), np.uint8) for c in cfg.cameras}
        inputs = pre.batch([(obs, "go")])
        _, gh, gw = inputs.image_grid_thw[0].tolist()
        rh, rw = gh * 16, gw * 16
        assert rh % 32 == 0 and rw % 32 == 0
        assert rh * rw <= 160_000
        assert abs(rh / rw - h / w) < 0.25 * h / w
        assert inputs.input_ids[0].tolist().count(151655) == 3 * (rh // 32) * (rw // 32)
    small = Preprocessor(cfg.replace(max_pixels=90_000), tokenizer)  # XR-0's budget
    inputs = small.batch([({c: np.zeros((480, 640, 3), np.uint8) for c in cfg.cameras}, "go")])
    assert (inputs.image_grid_thw[0, 1:].prod() * 256).item() <= 90_000


def test_left_padding(pre, cfg):
    a, b = make_obs(cfg, 0), make_obs(cfg, 1)
    inputs = pre.batch([(a.images, "go"),
                        (b.images, "go to the kitchen and open the fridge")])
    mask = inputs.attention_mask
    assert mask[1].all() and not mask[0].all()
    assert mask[0, -1] == 1 and mask[0, 0] == 0  # padding on the left
    assert (inputs.input_ids[0][mask[0] == 0] == 151643).all()
