"""Choice Policy head on the VLM (Qi et al. 2025, as used by XR-1).

The state is encoded by an MLP into one token and appended, with K action query tokens and K
score query tokens, after the vision-language tokens. The action queries' outputs become K
candidate chunks, the score queries' outputs K predicted L1 errors. The score queries come last,
so (causally) they see the action queries they score.
"""

from __future__ import annotations

import torch
from torch import nn

from .config import ChoiceConfig


class ChoiceHead(nn.Module):
    def __init__(self, cfg: ChoiceConfig, vlm_hidden: int, state_dim: int, chunk_size: int,
                 action_dim: int) -> None:
        super().__init__()
        k = cfg.num_candidates
        mid = cfg.state_mlp_hidden or vlm_hidden
        self.k, self.h, self.d = k, chunk_size, action_dim
        self.state_mlp = nn.Sequential(nn.Linear(state_dim, mid), nn.SiLU(), nn.Linear(mid, vlm_hidden))
        self.action_queries = nn.Parameter(torch.randn(k, vlm_hidden) * 0.02)
        self.score_queries = nn.Parameter(torch.randn(k, vlm_hidden) * 0.02)
        self.action_out = nn.Linear(vlm_hidden, chunk_size * action_dim)
        self.score_out = nn.Linear(vlm_hidden, 1)

    @property
    def num_tokens(self) -> int:
        return 1 + 2 * self.k

    def tokens(self, state: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
        """(B, 1 + 2K, hidden): [state, action queries, score queries]."""
        b = state.shape[0]
        s = self.state_mlp(state.to(self.state_mlp[0].weight.dtype))[:, None]
        q = torch.cat([self.action_queries, self.score_queries], dim=0)[None].expand(b, -1, -1)
        return torch.cat([s, q], dim=1).to(dtype)

    def read(self, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """From the VLM outputs at the appended tokens: candidates (B, K, H, D), scores (B, K)."""
        k = self.k
        cands = self.action_out(hidden[:, 1 : 1 + k]).view(-1, k, self.h, self.d)
        scores = self.score_out(hidden[:, 1 + k : 1 + 2 * k]).squeeze(-1)
        return cands, scores

    @staticmethod
    def select(cands: torch.Tensor, scores: torch.Tensor) -> torch.Tensor:
        """The single-pass action: the candidate with the lowest predicted error, (B, H, D)."""
        best = scores.argmin(dim=1)
        return cands[torch.arange(cands.shape[0], device=cands.device), best]
