"""How the model's forward and backward run: in one process, under DDP, or sharded (FSDP2).

The trainer calls the model's methods (encode_prefix, flow_output, ...), not its `forward`,
and DDP and FSDP act in `forward`. So the model is held by `_Closure`, a module whose forward
runs a function: `Engine.run(fn)` passes each loss (or validation) computation through it, and
the wrapper's hooks see every parameter the function uses.

  * "none" (world size 1) and "ddp": every rank keeps the whole model, weights and AdamW
    moments; DDP averages the gradients over ranks in the last micro-batch's backward
    (`no_sync` before). Precision "saved" computes in the checkpoint's own dtype (xr1-small:
    fp32; the paper's presets: bf16 throughout, AdamW moments too); "bf16" is mixed: fp32
    weights and moments, the forward autocast to bf16.
  * "fsdp": torch's `fully_shard` on each repeated layer (every nn.ModuleList entry) and on
    the whole: weights, gradients and AdamW moments are split over ranks, each layer gathered
    for its forward and backward. bf16 is FSDP's MixedPrecisionPolicy (bf16 compute, fp32
    gradient reduction, fp32 master weights).
Checkpoints stay in the single-process format: `model_state` and `optimizer_state` gather the
full tensors (on every rank: collectives) for rank 0 to write.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import torch
from torch import nn

from .distributed import World
from .state import load_optimizer, optimizer_tensors

SHARDS = ("none", "ddp", "fsdp")
PRECISIONS = ("saved", "bf16")  # the checkpoint's own dtype throughout, or mixed bf16


class _Closure(nn.Module):
    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, fn: Callable[[], object]) -> object:
        return fn()


class _Snapshot:
    """What save_checkpoint reads of a model (config, tied flag, tensors), from gathered tensors."""

    def __init__(self, model, tensors: dict[str, torch.Tensor]) -> None:
        self.cfg, self.tied = model.cfg, model.tied
        self._tensors = tensors

    def state_dict(self) -> dict[str, torch.Tensor]:
        sd = dict(self._tensors)
        if self.tied and "lm_head.weight" not in sd:
            sd["lm_head.weight"] = sd["model.language_model.embed_tokens.weight"]
        return sd


class Engine:
    def __init__(self, model: nn.Module, world: World, shard: str = "none",
                 precision: str = "saved") -> None:
        if shard not in SHARDS:
            raise ValueError(f"--shard {shard!r}: one of {SHARDS}")
        if precision not in PRECISIONS:
            raise ValueError(f"--precision {precision!r}: one of {PRECISIONS}")
        if not world.grouped and shard == "fsdp":
            raise ValueError("--shard fsdp splits the model over processes: start it with "
                             "torchrun --nproc_per_node N (N >= 2)")
        shard = ("ddp" if shard == "none" else shard) if world.grouped else "none"
        self.model, self.world, self.shard, self.precision = model, world, shard, precision
        self.device_type = torch.device(world.device).type
        self.root: nn.Module = _Closure(model)
        if shard == "ddp":
            from torch.nn.parallel import DistributedDataParallel

            # the gradients live in DDP's all-reduce buckets, not in a second copy beside them;
            # a trainable weight may go unused by a step's loss (an untied LM head, xr1-10b's,
            # without view questions): DDP then has to look for it, or its next step raises
            self.root = DistributedDataParallel(self.root, device_ids=None,
                                                gradient_as_bucket_view=True,
                                                find_unused_parameters=True)
        elif shard == "fsdp":
            self._fully_shard()

    def _fully_shard(self) -> None:
        from torch.distributed.fsdp import MixedPrecisionPolicy, fully_shard

        mp = MixedPrecisionPolicy()
        if self.precision == "bf16":
            mp = MixedPrecisionPolicy(param_dtype=torch.bfloat16, reduce_dtype=torch.float32)
        layers = [layer for m in self.model.modules() if isinstance(m, nn.ModuleList)
                  for layer in m]
        for layer in layers:
            if any(p.requires_grad for p in layer.parameters()):
                fully_shard(layer, mp_policy=mp)
        fully_shard(self.root, mp_policy=mp)

    def parameters(self) -> list[torch.Tensor]:
        """The trainable parameters, in the order the optimizer holds them."""
        return [p for p in self.model.parameters() if p.requires_grad]

    def run(self, fn: Callable[[], object]) -> object:
        """fn() through the wrapper (whose hooks gather, cast and reduce), bf16 autocast on."""
        # FSDP casts the gathered weights and each layer's inputs; what runs outside the
        # layers (the patch embedding, merger, heads: the root unit) needs autocast too
        cast = (torch.autocast(self.device_type, dtype=torch.bfloat16)
                if self.precision == "bf16" else contextlib.nullcontext())
        with cast:
            return self.root(fn)

    def micro_batch(self, sync: bool):
        """The context of one micro-batch's forward and backward; sync False keeps its
        gradients local (every micro-batch of a step but the last)."""
        if self.shard == "fsdp":
            self.root.set_requires_gradient_sync(sync)
        if not sync and self.shard == "ddp":
            return self.root.no_sync()
        return contextlib.nullcontext()

    def clip_grad_norm(self, max_norm: float) -> float:
        norm = torch.nn.utils.clip_grad_norm_(self.parameters(), max_norm)
        if hasattr(norm, "full_tensor"):  # a DTensor under FSDP: the norm over all shards
            norm = norm.full_tensor()
        return float(norm)

    # --- the single-process checkpoint format --------------------------------------------
    def model_state(self):
        """Something save_checkpoint writes: the model itself, or (FSDP) its gathered tensors
        (a collective: every rank calls it; the tensors are complete on rank 0)."""
        if self.shard != "fsdp":
            return self.model
        from torch.distributed.checkpoint.state_dict import StateDictOptions, get_model_state_dict

        full = get_model_state_dict(self.root, options=StateDictOptions(full_state_dict=True,
                                                                         cpu_offload=True))
        return _Snapshot(self.model, {k.removeprefix("model."): v for k, v in full.items()})

    def optimizer_state(self, opt: torch.optim.Optimizer) -> tuple[dict, dict]:
        """(tensors, meta) as state.optimizer_tensors writes them, by parameter number (FSDP:
        a collective, complete on rank 0)."""
        if self.shard != "fsdp":
            return optimizer_tensors(opt)
        from torch.distributed.checkpoint.state_dict import (
            StateDictOptions,
            get_optimizer_state_dict,
        )

        full = get_optimizer_state_dict(self.root, opt, options=StateDictOptions(
            full_state_dict=True, cpu_offload=True))
        if not self.world.main:  # cpu_offload leaves the gathered state on rank 0 only
            return {}, {}
        return optimizer_tensors(_numbered(full))

    def load_optimizer_state(self, opt: torch.optim.Optimizer, tensors: dict, meta: dict) -> None:
        if self.shard != "fsdp":
            load_optimizer(opt, tensors, meta)
            return
        from torch.distributed.checkpoint.state_dict import (
            StateDictOptions,
            get_optimizer_state_dict,
            set_optimizer_state_dict,
        )

        names = [n for g in get_optimizer_state_dict(self.root, opt)["param_groups"]
                 for n in g["params"]]
        numbered = _Holder()
        load_optimizer(numbered, tensors, meta)
        sd = numbered.sd
        state = {names[i]: v for i, v in sd["state"].items()}
        groups, at = [], 0
        for g in sd["param_groups"]:
            k = len(g["params"])
            groups.append({**g, "params": names[at:at + k]})
            at += k
        set_optimizer_state_dict(self.root, opt, {"state": state, "param_groups": groups},
                                 options=StateDictOptions(full_state_dict=True))


class _Holder:
    """Takes what load_optimizer builds (a numbered state dict) instead of an optimizer."""

    def load_state_dict(self, sd: dict) -> None:
        self.sd = sd


class _NumberedState:
    """An optimizer look-alike whose state_dict is a full FSDP one renumbered 0..n-1."""

    def __init__(self, sd: dict) -> None:
        self._sd = sd

    def state_dict(self) -> dict:
        return self._sd


def _numbered(full: dict) -> _NumberedState:
    names = [n for g in full["param_groups"] for n in g["params"]]
    number = {n: i for i, n in enumerate(names)}
    groups = [{**g, "params": [number[n] for n in g["params"]]} for g in full["param_groups"]]
    state = {number[n]: st for n, st in full["state"].items()}
    return _NumberedState({"state": state, "param_groups": groups})
