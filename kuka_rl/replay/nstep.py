"""n-step returns (Sutton & Barto 2018, §7.1) for the short, terminally rewarded episodes of this task.

A stored transition t of an episode becomes (s_t, a_t, R_t, s_{t+m}, d_{t+m-1}) with
R_t = sum_{k<m} gamma^k r_{t+k} and m = min(n, T - t): the target bootstraps with gamma^n from s_{t+n},
or not at all once the window reaches the episode's end. The agent is built with gamma^n as its
discount (``kuka_rl.training.learning.agent_hyperparams``), so no agent changes. With n = 8 (the
horizon) every target is the episode's discounted return: Monte Carlo.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def n_step_transitions(arrays: Mapping[str, np.ndarray], n: int, gamma: float) -> dict[str, np.ndarray]:
    """n-step transitions of consecutive episodes (``done`` = 1 ends one). A window that ends without a
    terminal before n steps (a cut-off tail, e.g. a burn-in file's last episode) is dropped: its bootstrap
    would need gamma^m, m < n."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    reward, done = np.asarray(arrays["reward"], dtype=np.float64), np.asarray(arrays["done"])
    total = len(reward)
    keep, returns, ends = [], [], []
    for t in range(total):
        acc, end = 0.0, t
        for k in range(n):
            end = t + k
            if end >= total:
                end = -1
                break
            acc += gamma ** k * reward[end]
            if done[end] > 0:
                break
        if end < 0 or (done[end] == 0 and end - t + 1 < n):
            continue
        keep.append(t)
        returns.append(acc)
        ends.append(end)
    rows, last = np.asarray(keep, dtype=np.int64), np.asarray(ends, dtype=np.int64)
    out = {key: np.asarray(value)[rows] for key, value in arrays.items() if key not in ("next_obs", "done", "reward")}
    out["reward"] = np.asarray(returns, dtype=np.float32)
    out["next_obs"] = np.asarray(arrays["next_obs"])[last]
    out["done"] = np.asarray(arrays["done"])[last]
    return out
