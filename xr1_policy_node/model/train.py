"""One training step, with the paper's loss or the release's (`XR1Config.loss`).

paper:   L = L_flow + (WTA L1 + score regression) + lambda * L_NTP          (eq. 1)
(L_flow: the DiT output's MSE against the velocity a - eps, or against the chunk a when
XR1Config.flow_prediction is "sample"; the release's terms compare the same pair)
release: L = 0.5 weighted MSE + c FFT-over-time + 0.5 WTA L1 + 0.5 score MSE (+ lambda L_NTP
         when text batches are given), the weights the error of a prefix-conditioned sample.

Each sample gets one VLM pass and `flow_samples_per_vlm_pass` (4) flow-matching timesteps that
share its K/V. With probability `prefix_prob` a sample's first P ~ U{1..max_prefix} actions are
given clean (excluded from the loss; the DiT tells them apart by the position gap after them),
as the release trains asynchronous execution; when P > 2, each prefix action but the last two
is hidden from the later tokens with probability `prefix_hide_prob`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .flow import euler_integrate, flow_target, grid_tau, noisy_actions, sample_tau
from .losses import choice_loss, flow_loss, ntp_loss, release_flow_loss
from .modeling import XR1Model
from .norm import NormStats
from .observation import Observation, check_observation
from .prompt import Preprocessor


@dataclass
class NTPBatch:
    """Vision-language co-training data (text only here): ids, labels (-100 = ignore)."""

    input_ids: torch.Tensor  # (B, L)
    labels: torch.Tensor  # (B, L)
    attention_mask: torch.Tensor | None = None


@dataclass
class TrainBatch:
    observations: Sequence[Observation]
    instructions: Sequence[str]
    actions: np.ndarray  # (B, H, D) denormalised, relative to each observation's state
    action_mask: np.ndarray | None = None  # (B, D) bool, False where the robot lacks a dimension
    ntp: NTPBatch | None = None
    # (B, H, D) denormalised, relative to each observation's state: the chunk the robot was
    # executing (data/committed.py), NaN rows where none was; shown as the clean prefix when
    # XR1Config.prefix_source is "executed"
    committed: np.ndarray | None = None
    # (question, answer) about each observation's own views (data/view_questions.py), trained
    # with the next-token loss when XR1Config.view_qa_weight > 0
    questions: Sequence[tuple[str, str]] | None = None
    # the closed set of answers those questions have: the loss then scores each answer token
    # against these answers' tokens only. A 64-wide model with a frozen 150k-token embedding
    # cannot be confident over the whole vocabulary, so the loss stayed near 4 nats there
    answer_choices: Sequence[str] | None = None


class Trainer:
    def __init__(self, model: XR1Model, preprocessor: Preprocessor, norm: NormStats,
                 optimizer: torch.optim.Optimizer | None = None, lr: float = 1e-3, seed: int = 0,
                 max_grad_norm: float = 1.0) -> None:
        self.model = model
        self.pre = preprocessor
        self.norm = norm
        self.cfg = model.cfg
        self.opt = optimizer or torch.optim.AdamW(
            [p for p in model.parameters() if p.requires_grad], lr=lr, weight_decay=0.0)
        self.gen = torch.Generator(device=model.device).manual_seed(seed)
        self.max_grad_norm = max_grad_norm
        self._std = torch.from_numpy(norm.action_scale).to(model.device)
        self._answer_vocabs: dict[tuple[str, ...], set[int]] = {}

    def _inputs(self, batch: TrainBatch):
        cfg = self.cfg
        b = len(batch.observations)
        if len(batch.instructions) != b:
            raise ValueError(f"{b} observations but {len(batch.instructions)} instructions")
        actions = np.asarray(batch.actions)
        if actions.shape != (b, cfg.chunk_size, cfg.action_dim) or not np.all(np.isfinite(actions)):
            raise ValueError(f"actions must be finite with shape {(b, cfg.chunk_size, cfg.action_dim)}")
        samples, states = [], []
        for obs, text in zip(batch.observations, batch.instructions, strict=True):
            images, state = check_observation(obs, cfg)
            self.pre.instruction_ids(text)  # validates
            samples.append((images, text))
            states.append(self.norm.normalise_state(state))
        dim_mask = np.array(cfg.action_loss_mask, dtype=bool)[None].repeat(b, 0)
        if batch.action_mask is not None:
            if np.shape(batch.action_mask) != (b, cfg.action_dim):
                raise ValueError(f"action_mask must be (B, D) = {(b, cfg.action_dim)}")
            dim_mask &= np.asarray(batch.action_mask, dtype=bool)
        dev, dt = self.model.device, self.model.dtype
        inputs = self.pre.batch(samples).to(dev, dt)
        state = torch.from_numpy(np.stack(states)).to(dev)
        acts = torch.from_numpy(self.norm.normalise_actions(actions)).to(dev)
        mask = torch.from_numpy(dim_mask).to(dev, torch.float32)[:, None, :]  # (B, 1, D)
        return inputs, state, acts, mask

    def _prefix_lengths(self, n: int) -> torch.Tensor:
        cfg, dev = self.cfg, self.model.device
        if cfg.max_prefix == 0 or cfg.prefix_prob == 0:
            return torch.zeros(n, dtype=torch.long, device=dev)
        if cfg.loss == "release":  # the release draws one prefix length per batch
            use = float(torch.rand(1, generator=self.gen, device=dev)) < cfg.prefix_prob
            length = int(torch.randint(1, cfg.max_prefix + 1, (1,), generator=self.gen, device=dev))
            return torch.full((n,), length if use else 0, dtype=torch.long, device=dev)
        use = torch.rand(n, generator=self.gen, device=dev) < cfg.prefix_prob
        length = torch.randint(1, cfg.max_prefix + 1, (n,), generator=self.gen, device=dev)
        return torch.where(use, length, torch.zeros_like(length))

    def _committed(self, batch: TrainBatch) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The batch's executing chunks, normalised, and which samples have one; None unless
        the config shows them as prefixes."""
        if self.cfg.prefix_source != "executed" or batch.committed is None:
            return None
        c = np.asarray(batch.committed, dtype=np.float32)
        if c.shape != np.shape(batch.actions):
            raise ValueError(f"committed must have the actions' shape {np.shape(batch.actions)}, got {c.shape}")
        valid = np.isfinite(c).all(axis=(1, 2))
        c = np.where(valid[:, None, None], c, np.asarray(batch.actions, dtype=np.float32))
        dev = self.model.device
        return (torch.from_numpy(self.norm.normalise_actions(c)).to(dev),
                torch.from_numpy(valid).to(dev))

    def _prefix_and_goal(self, a: torch.Tensor, committed, plen: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor]:
        """(what the clean prefix positions show, the chunk the flow is trained towards).

        Shown: the label's own first actions, or (prefix_source "executed") the executing chunk
        where the sample has one, plus the prefix_noise_std offset. The goal is the label,
        eased from an executed prefix's end onto it over prefix_ease_steps."""
        shown, goal = a, a
        if committed is not None:
            comm, valid = committed
            use = valid & (plen > 0)
            shown = torch.where(use[:, None, None], comm, a)
            goal = ease_onto_label(a, comm, torch.where(use, plen, 0), self.cfg.prefix_ease_steps,
                                   self._std)
        std = self.cfg.prefix_noise_std
        if std > 0:  # stands for the model's own earlier error
            off = torch.randn((a.shape[0], 1, a.shape[2]), generator=self.gen, device=a.device)
            shown = shown + std * off
        return shown, goal

    def _hidden_prefix(self, plen: torch.Tensor, h: int) -> torch.Tensor | None:
        """(N, H) bool: prefix actions hidden from the later tokens (never the last two)."""
        p = self.cfg.prefix_hide_prob
        if p == 0 or not bool((plen > 2).any()):
            return None
        j = torch.arange(h, device=plen.device)[None]
        eligible = j < (plen[:, None] - 2)
        draw = torch.rand(plen.shape[0], h, generator=self.gen, device=plen.device) < p
        return eligible & draw

    def losses(self, batch: TrainBatch) -> dict[str, torch.Tensor]:
        cfg, model = self.cfg, self.model
        inputs, state, acts, dim_mask = self._inputs(batch)
        b, h, d = acts.shape
        n = cfg.flow_samples_per_vlm_pass
        prefix = model.encode_prefix(inputs, state)

        # Flow matching: n timesteps per sample (one tau each), one VLM pass.
        a = acts.repeat_interleave(n, 0)
        eps = torch.randn(a.shape, generator=self.gen, device=a.device)
        tau = sample_tau(b * n, self.gen, cfg.tau_beta_alpha, cfg.tau_scale, a.device)
        tau = grid_tau(tau, cfg.tau_grid_prob, cfg.num_steps, cfg.step_dt, self.gen)
        plen = self._prefix_lengths(b * n)
        clean = torch.arange(h, device=a.device)[None] < plen[:, None]
        committed = self._committed(batch)
        if committed is not None:
            committed = tuple(t.repeat_interleave(n, 0) for t in committed)
        shown, goal = self._prefix_and_goal(a, committed, plen)
        x_t = torch.where(clean[..., None], shown, noisy_actions(goal, eps, tau))
        mask_n = dim_mask.repeat_interleave(n, 0)
        pred = model.flow_output(prefix.repeat(n), state.repeat_interleave(n, 0), x_t, tau, plen,
                                 action_mask=mask_n, hidden=self._hidden_prefix(plen, h))
        target = flow_target(cfg.flow_prediction, goal, eps)
        flow_mask = mask_n * (~clean).float()[:, :, None]
        l_flow = flow_loss(pred, target, flow_mask)
        out = {"flow": l_flow}
        if cfg.loss == "release":
            p = int(plen[0])  # one length per batch in this recipe
            weight = self._error_weight(prefix.repeat(n), state.repeat_interleave(n, 0), goal,
                                        shown[:, :p], eps, p, mask_n)
            rel = release_flow_loss(pred[:, p:], target[:, p:], mask_n.expand_as(a)[:, p:],
                                    weight, self._fft_excluded())
            out.update(mse=rel.mse, fft=rel.fft)
            total = 0.5 * rel.mse + cfg.fft_weight * rel.fft
        else:
            total = l_flow

        # Choice Policy on the VLM (the release weighs it 0.5, the paper 1).
        if model.choice_head is not None:
            ch = choice_loss(prefix.candidates, prefix.scores, acts, dim_mask)
            out.update(wta=ch.wta, score=ch.score)
            w = 0.5 if cfg.loss == "release" else 1.0
            total = total + w * (ch.wta + ch.score)
        if cfg.view_qa_weight > 0 and batch.questions is not None:
            l_qa = self._view_qa(batch)
            out["view_qa"] = l_qa
            total = total + cfg.view_qa_weight * l_qa
        if batch.ntp is not None:
            l_ntp = self._ntp(batch.ntp)
            out["ntp"] = l_ntp
            total = total + cfg.ntp_weight * l_ntp
        out["total"] = total
        return out

    def _fft_excluded(self) -> list[int]:
        """The base velocity dims: left out of the release's frequency loss."""
        return [i for e in self.cfg.action_layout if e.kind == "base_vel" for i in range(e.start, e.stop)]

    @torch.no_grad()
    def _error_weight(self, prefix, state, a, fixed, eps, p: int, mask) -> torch.Tensor:
        """The release's per-element weight: |chunk sampled with the prefix `fixed` - target a|
        on the actions after it (ones without a prefix); normalised and clamped in the loss."""
        if p == 0:
            return torch.ones_like(a[:, p:])

        def field(x, tau, _step):
            return self.model.velocity(prefix, state, x, tau, p, action_mask=mask).float()

        sampled = euler_integrate(field, eps, self.cfg.num_steps, self.cfg.step_dt, fixed)
        return (sampled[:, p:] - a[:, p:]).abs()

    def _ntp(self, ntp: NTPBatch) -> torch.Tensor:
        dev = self.model.device
        mask = None if ntp.attention_mask is None else ntp.attention_mask.to(dev)
        hidden = self.model.model(input_ids=ntp.input_ids.to(dev), attention_mask=mask).last_hidden_state
        return ntp_loss(self.model.lm_head(hidden), ntp.labels.to(dev))

    def _view_qa(self, batch: TrainBatch) -> torch.Tensor:
        """Next-token loss on the answers to questions about each sample's views."""
        if len(batch.questions) != len(batch.observations):
            raise ValueError(f"{len(batch.observations)} observations but "
                             f"{len(batch.questions)} questions")
        samples = [(check_observation(obs, self.cfg)[0], q, a)
                   for obs, (q, a) in zip(batch.observations, batch.questions, strict=True)]
        inputs, labels = self.pre.question_batch(samples)
        dev = self.model.device
        inputs, labels = inputs.to(dev, self.model.dtype), labels.to(dev)
        hidden = self.model.vlm_hidden_states(inputs)
        # logits only where a token is predicted: the vocabulary is 150k wide
        want = labels[:, 1:] != -100
        h, target = hidden[:, :-1][want], labels[:, 1:][want]
        if batch.answer_choices:
            vocab = torch.tensor(sorted(self._answer_vocab(batch.answer_choices)
                                        | set(target.tolist())), device=dev)
            logits = h @ self.model.lm_head.weight[vocab].T
            target = torch.searchsorted(vocab, target)
        else:
            logits = self.model.lm_head(h)
        return torch.nn.functional.cross_entropy(logits.float(), target)

    def _answer_vocab(self, choices: Sequence[str]) -> set[int]:
        """The token ids of a closed answer set (and <|im_end|>), tokenised once per set."""
        key = tuple(choices)
        if key not in self._answer_vocabs:
            ids = {self.pre.ids["im_end"]}
            for c in key:
                ids.update(self.pre.tok(c, add_special_tokens=False)["input_ids"])
            self._answer_vocabs[key] = ids
        return self._answer_vocabs[key]

    def train_step(self, batch: TrainBatch) -> dict[str, float]:
        """One optimiser step; returns the loss terms as floats."""
        self.model.train()
        losses = self.losses(batch)
        self.opt.zero_grad(set_to_none=True)
        losses["total"].backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.max_grad_norm)
        self.opt.step()
        out = {k: float(v.detach()) for k, v in losses.items()}
        out["grad_norm"] = float(grad_norm)
        return out


def ease_onto_label(label: torch.Tensor, prefix: torch.Tensor, plen: torch.Tensor, steps: int,
                    std: torch.Tensor) -> torch.Tensor:
    """The label with the gap at each sample's prefix end carried on and faded out.

    label, prefix: (N, H, D) normalised; plen (N,) prefix lengths (0: none); std (H, D) the
    action stds. In raw units, step i > P - 1 becomes label_i + w_i (prefix - label)_{P-1},
    w_i = 1 - (i - P + 1) / steps clamped at 0: the chunk goes on from the prefix's last
    action and is the label again `steps` steps later. Steps up to P - 1 are left as they are.
    """
    if steps == 0:
        return label
    n, h, _ = label.shape
    i = torch.arange(h, device=label.device)[None]
    last = (plen - 1).clamp(min=0)
    rows = torch.arange(n, device=label.device)
    gap = (prefix - label)[rows, last] * std[last]  # (N, D), raw units
    w = (1.0 - (i - last[:, None]).float() / steps).clamp(min=0.0)
    w = torch.where((i > last[:, None]) & (plen[:, None] > 0), w, torch.zeros_like(w))
    return label + w[..., None] * gap[:, None, :] / std[None]
