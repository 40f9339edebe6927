"""`xr1-small`: a preset derived from `tiny` that learns the sim task on 2 CPU cores.

What changes against `tiny`, and why:
  * state_dim 38: the robot's state layout (robot.yaml state_layout), not tiny's 32;
  * views of 64x64 (max_pixels): 4 tokens per view after the 2x2 merge; the cubes stay a few
    pixels wide in the ego view and large in the wrist views;
  * the tokenizer: Qwen3's own (`tokenizer="qwen3"`, the default since #15), so no word of an
    instruction is unknown; its 151,936-row embedding (tied with the LM head) is 9.7 M
    parameters and 39 MB of the checkpoint, at no cost per inference (a lookup) and about
    one AdamW update of 9.7 M floats per training step. The earlier checkpoints used a
    word-level vocabulary of a few dozen tokens (`tokenizer="words"`): the tokenizer.json in
    the checkpoint carries it, the config's special-token ids point into it, and unknown words
    map to a plain (non-special) `<unk>` token;
  * a DiT of width 64 and a vision tower of width 64 (tiny: 32), still under 1 M parameters;
  * noise_scale 1 at inference since #15 (a sample of the flow, as the paper serves it). The
    earlier checkpoints were served with 0 (the ODE from the prior's mean): their samples
    scattered by centimetres at the grasp (4/6 in-process successes at 0, 1/6 at 1).
    checkpoints/README.md has the side-by-side of the current one. Training is the same either
    way (noise ~ N(0, I)).
"""

from __future__ import annotations

import re
from pathlib import Path

from xr1_policy_node.model.config import ChoiceConfig, DiTConfig, XR1Config
from xr1_policy_node.model.presets import tiny

PRESET_NAME = "xr1-small"
IMAGE_SIDE = 64
SPECIAL_TOKENS = ("<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|vision_start|>",
                  "<|vision_end|>", "<|image_pad|>", "<|video_pad|>")
UNK = "<unk>"
# The prompt template's words (model/prompt.py) and a task vocabulary; lower-cased.
TEMPLATE_TEXT = ("user The following observations are captured from multiple views. # Ego View "
                 "# Left-Wrist View # Right-Wrist View Generate robot actions for the task: "
                 "/no_cot assistant <cot></cot>")
TASK_WORDS = ("put pick place move grab take lift drop the a an in into on onto to up and it "
              "of from red green blue yellow cube block box object bin basket tray left right "
              "please then , . ! ? ' -")


def words_of(text: str) -> list[str]:
    """The word-level pre-tokenisation the tokenizer applies (lower-cased \\w+ | punctuation)."""
    return re.findall(r"\w+|[^\w\s]+", text.lower())


def build_tokenizer(extra_text: str = ""):
    """A word-level tokenizer: special tokens first (ids 0..6), then `<unk>`, then the words."""
    from tokenizers import Regex, Tokenizer, decoders, models, normalizers, pre_tokenizers
    from transformers import PreTrainedTokenizerFast

    vocab: dict[str, int] = {}
    for tok in (*SPECIAL_TOKENS, UNK):
        vocab[tok] = len(vocab)
    for w in words_of(f"{TEMPLATE_TEXT} {TASK_WORDS} {extra_text}"):
        vocab.setdefault(w, len(vocab))
    tk = Tokenizer(models.WordLevel(vocab, unk_token=UNK))
    tk.normalizer = normalizers.Lowercase()
    tk.pre_tokenizer = pre_tokenizers.Split(Regex(r"\w+|[^\w\s]+"), behavior="isolated")
    tk.pre_tokenizer = pre_tokenizers.Sequence([pre_tokenizers.WhitespaceSplit(), tk.pre_tokenizer])
    tk.decoder = decoders.WordPiece()  # joins words with spaces
    tk.add_special_tokens(list(SPECIAL_TOKENS))
    return PreTrainedTokenizerFast(tokenizer_object=tk)


TOKENIZERS = ("qwen3", "words")


def small_config(vocab_size: int | None = None, image_side: int = IMAGE_SIDE) -> XR1Config:
    """vocab_size None: Qwen3's vocabulary and special-token ids (as `tiny`); else a word-level
    vocabulary of that size with the special tokens first. image_side: views resized to at
    most image_side^2 pixels ((image_side / 32)^2 tokens per view after the 2x2 merge)."""
    base = tiny()
    text = dict(base.vlm["text_config"])
    ids = {}
    if vocab_size is not None:
        text["vocab_size"] = vocab_size
        ids = {name: SPECIAL_TOKENS.index(tok) for name, tok in (
            ("image_token_id", "<|image_pad|>"), ("video_token_id", "<|video_pad|>"),
            ("vision_start_token_id", "<|vision_start|>"), ("vision_end_token_id", "<|vision_end|>"))}
    # Weights drawn with std 1/sqrt(width), not Hugging Face's 0.02 (made for width 1024+): at
    # width 64 a 0.02 Linear scales its input by 0.16, attention starts uniform, and the VLM
    # trained from scratch sat at chance on the first-frame arm choice for ~1000 steps.
    # Measured on 2000 first frames (full task), 1500 steps: 136/200 unseen first frames
    # with this init, 88/200 (one arm for every frame) with 0.02 (checkpoints/README.md).
    init_std = 64 ** -0.5
    text["initializer_range"] = init_std
    vision = dict(base.vlm["vision_config"], hidden_size=64, intermediate_size=128, num_heads=4,
                  initializer_range=init_std)
    return base.replace(
        name=PRESET_NAME,
        vlm={**base.vlm, "text_config": text, "vision_config": vision, **ids},
        dit=DiTConfig(hidden_size=64, intermediate_size=256, num_attention_heads=4,
                      time_freq_dim=64),
        choice=ChoiceConfig(num_candidates=4),
        state_dim=38,
        min_pixels=32 * 32,
        max_pixels=image_side * image_side,
        noise_scale=1.0,
    )


def init_small_checkpoint(out: Path | str, seed: int, instructions: list[str] = (),
                          tokenizer: str = "qwen3", image_side: int = IMAGE_SIDE) -> Path:
    """A random-initialised `xr1-small` checkpoint: Qwen3's tokenizer, or ("words") a
    word-level vocabulary that covers `instructions`."""
    import torch

    from xr1_policy_node.model.checkpoint import save_checkpoint
    from xr1_policy_node.model.modeling import TORCH_DTYPES, XR1Model
    from xr1_policy_node.model.norm import NormStats
    from xr1_policy_node.model.prompt import load_tokenizer

    if tokenizer not in TOKENIZERS:
        raise ValueError(f"tokenizer must be one of {TOKENIZERS}, got {tokenizer!r}")
    if tokenizer == "qwen3":
        tok, cfg = load_tokenizer(), small_config(image_side=image_side)
    else:
        tok = build_tokenizer(" ".join(instructions))
        cfg = small_config(vocab_size=len(tok), image_side=image_side)
    torch.manual_seed(seed)
    model = XR1Model(cfg).to(TORCH_DTYPES[cfg.dtype])
    norm = NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    return save_checkpoint(out, model, norm, tok)
