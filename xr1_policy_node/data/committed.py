"""What the robot was executing when each demo frame was taken: the prefix the node would commit.

The recorder publishes a chunk at every frame but executes only every `exec_every`-th one;
in between, the robot runs the last executed chunk. Served, the node hands the model the rest
of the chunk it is executing, re-expressed relative to the new observation's state. A label
chunk's own first actions start at the measured state, while the executing chunk leads it by
the tracking lag: in build/demos_ts the label's first EE target is 2.0 mm (median) from the
measured EE, the executing chunk's is 7.7 mm (p90 21 mm). A model trained on the first kind
of prefix and served the second carried the motion on past the bin.
"""

from __future__ import annotations

import numpy as np

from xr1_policy_node.kinematics.codec import ActionCodec, ChunkTargets


def executing_continuations(frames: np.ndarray, stamps: np.ndarray, actions: np.ndarray,
                            refs: np.ndarray, codec: ActionCodec, exec_every: int,
                            step_dt: float) -> np.ndarray:
    """(N, H, D): for each chunk n, the actions of the last chunk executed before its frame,
    from the step due at n's stamp on, relative to n's reference state; past that chunk's end
    its last action is held. NaN rows where no executed chunk came before (the first frame).

    frames: (N,) frame number of each chunk within the episode (chunk k at frame k, executed
    when k % exec_every == 0); stamps (N,) s; actions (N, H, D); refs (N, n) reference q.
    """
    if exec_every < 1:
        raise ValueError(f"exec_every must be >= 1, got {exec_every}")
    frames = np.asarray(frames, dtype=np.int64)
    n, h, d = actions.shape
    out = np.full((n, h, d), np.nan, dtype=np.float32)
    row_of = {int(f): i for i, f in enumerate(frames)}
    decoded: dict[int, ChunkTargets] = {}
    for i, f in enumerate(frames):
        g = (int(f) - 1) // exec_every * exec_every  # the last executed frame before f
        j = row_of.get(g)
        if f <= 0 or j is None:
            continue
        if j not in decoded:
            decoded[j] = codec.decode(actions[j], refs[j])
        start = int(round((stamps[i] - stamps[j]) / step_dt))
        out[i] = codec.encode(_window(decoded[j], start, h), refs[i])
    return out


def _window(t: ChunkTargets, start: int, h: int) -> ChunkTargets:
    """Steps start .. start + h - 1 of `t`, its last step held past its end."""
    idx = np.minimum(np.arange(start, start + h), t.horizon - 1)
    return ChunkTargets(
        horizon=h, ee={a: v[idx] for a, v in t.ee.items()},
        gripper={a: v[idx] for a, v in t.gripper.items()},
        joints={j: v[idx] for j, v in t.joints.items()},
        base_twist=None if t.base_twist is None else t.base_twist[idx])


__all__ = ["executing_continuations"]
