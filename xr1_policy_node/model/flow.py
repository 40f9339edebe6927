"""Flow matching pieces (paper section 2): tau = 1 is clean data, tau = 0 is noise.

noisy = tau * a + (1 - tau) * eps, target velocity a - eps, inference a <- a + dt * v from tau = 0.
The DiT predicts that velocity (the release), or the clean chunk itself (XR1Config.flow_prediction
"sample"), which the sampler turns into the velocity of the straight path through x that ends on it.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

VelocityField = Callable[[torch.Tensor, torch.Tensor, int], torch.Tensor]  # (x, tau (B,), step)


def sample_tau(n: int, generator: torch.Generator, alpha: float = 1.5, scale: float = 0.999,
               device: torch.device | str = "cpu") -> torch.Tensor:
    """tau = (1 - u) * scale with u ~ Beta(alpha, 1).

    Beta(alpha, 1) has CDF u^alpha, so u = U^(1/alpha) with U uniform: exact, and driven by our
    own generator (torch.distributions cannot take one).
    """
    uni = torch.rand(n, generator=generator, device=device)
    return (1.0 - uni.pow(1.0 / alpha)) * scale


def grid_tau(tau: torch.Tensor, prob: float, num_steps: int, dt: float,
             generator: torch.Generator) -> torch.Tensor:
    """tau with each entry replaced, with probability `prob`, by one of the Euler sampler's
    query points i * dt (i in 0..num_steps-1), drawn uniformly."""
    if prob == 0:
        return tau  # draws nothing: the Beta-only training stream stays as it was
    use = torch.rand(tau.shape, generator=generator, device=tau.device) < prob
    i = torch.randint(0, num_steps, tau.shape, generator=generator, device=tau.device)
    return torch.where(use, i.to(tau.dtype) * dt, tau)


def noisy_actions(actions: torch.Tensor, eps: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
    """tau * a + (1 - tau) * eps, tau broadcast per sample (B,) or per token (B, H)."""
    t = _broadcast(tau, actions)
    return t * actions + (1 - t) * eps


def _broadcast(tau: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """tau (B,) or (B, H) viewed with trailing 1s to broadcast over `like` (B, H, D)."""
    return tau.view(*tau.shape, *([1] * (like.dim() - tau.dim())))


# Floor of 1 - tau when a predicted sample becomes a velocity: the sampler never queries past
# 1 - step_dt, and training draws tau <= tau_scale (0.999), so this only keeps the division finite.
MIN_REMAINING = 1e-3


def flow_target(prediction: str, actions: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    """What the DiT's output is trained towards: the velocity a - eps, or the sample a."""
    return actions if prediction == "sample" else actions - eps


def velocity_from_sample(sample: torch.Tensor, x: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
    """(a_hat - x) / (1 - tau): the constant velocity that takes x at tau to a_hat at tau = 1.

    An Euler step of dt = 1 - tau with it lands exactly on a_hat, so the sampler's last step
    returns the model's last predicted sample. tau (B,) or (B, H).
    """
    t = _broadcast(tau, x).to(x.dtype)
    return (sample - x) / (1 - t).clamp_min(MIN_REMAINING)


def euler_integrate(
    field: VelocityField,
    x0: torch.Tensor,  # (B, H, D) noise at tau = 0
    num_steps: int,
    dt: float,
    fixed: torch.Tensor | None = None,  # (B, P, D) clean prefix actions, held through integration
    on_step: Callable[[int], None] | None = None,
    fixed_len: torch.Tensor | None = None,  # (B,) per-sample prefix lengths <= P; None: all P
) -> torch.Tensor:
    """Integrate x from tau = 0 with `num_steps` Euler steps of `dt` (tau = i * dt at step i).

    The first P actions are the clean prefix: they start as `fixed`, the field gives them zero
    velocity (the release's convention), and they are put back after each step anyway, so they
    leave the integrator exactly as they came in whatever the field does. With `fixed_len`
    (a batch of different prefix lengths, `fixed` padded to the longest) sample b holds only its
    first fixed_len[b] actions; the rest of its first P rows integrate like any other action.
    """
    x = x0.clone()
    p = 0 if fixed is None else fixed.shape[1]
    held = None if fixed_len is None or not p else (
        torch.arange(p, device=x.device)[None] < fixed_len.to(x.device)[:, None])[..., None]

    def hold(x: torch.Tensor) -> None:
        if held is None:
            x[:, :p] = fixed
        else:
            x[:, :p] = torch.where(held, fixed, x[:, :p])

    if p:
        hold(x)
    for i in range(num_steps):
        tau = torch.full((x.shape[0],), i * dt, dtype=torch.float32, device=x.device)
        x = x + dt * field(x, tau, i)
        if p:
            hold(x)
        if on_step is not None:
            on_step(i)
    return x
