"""Replay buffers: a uniform ring buffer and prioritized experience replay (PER).

Storage is preallocated numpy arrays, one per field (memory fixed at construction, a batch is one
indexing per field):

- ``obs``, ``next_obs``: float32 ``(capacity, obs_dim)`` (goal-conditioned obs for HER: obs + goal).
- ``action``: ``(capacity, *action_shape)`` of ``action_dtype``: float32 ``(act_dim,)`` for DDPG, int64 ``()``
  for Double DQN.
- ``reward``: float32, the task reward as the env gave it.
- ``done``: float32 terminal flag; ``object_id``: int64 (-1 when not given).
- ``extrinsic`` (only with ``store_extrinsic=True``): float32 GER term R_g, kept apart from ``reward`` so a
  refitted Gaussian can rewrite it (``set_extrinsic``); the training reward is ``reward + extrinsic``
  (report §4.5: R_new = R + R_g).

``PrioritizedReplayBuffer`` offers two schemes over a ``SumTree``:

- ``"report"`` (report §4.2): alpha = 0.4; burn-in transitions get priority = reward; new transitions during
  training get 1.0; after an update pr = min(|TD| + epsilon, error_bound) with epsilon = 0.01 and
  error_bound = 1.0 (pass 2.0 with GER, report §4.5); p_i = pr_i^alpha / sum_j pr_j^alpha; no importance
  weights (all ones).
- ``"schaul"`` (Schaul et al. 2015, proportional): alpha = 0.6; new transitions get the largest priority
  seen so far; pr = |TD| + epsilon (bounded only if ``error_bound`` is given); importance weights
  w_i = (N p_i)^-beta / max_j w_j with beta annealed linearly from ``beta0`` to 1 over ``beta_steps``
  calls to ``sample``. max_j w_j is taken over the whole buffer (from the smallest priority, as in
  OpenAI baselines), so weights are <= 1 and comparable across batches.

Zero priorities: a burn-in failure has reward 0, which the report's rule would turn into priority 0, a
transition that is never sampled until something else touches it. We floor every priority at ``epsilon``
(the report's own reason for epsilon: "to avoid zero priority"), so burn-in failures are sampled rarely
but not never. Every stored priority lies in [epsilon, error_bound].

Both schemes sample stratified, as Schaul does: the total priority is cut into ``batch_size`` equal
segments and one value is drawn uniformly in each.

``state_dict()`` holds only numpy arrays (scalars as 0-d arrays), so it can go straight to
``safetensors.numpy.save_file``; it includes the sampling RNG state, so a resumed run samples exactly as
the uninterrupted one would.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from kuka_rl.replay.sum_tree import SumTree

_FIELDS = ("obs", "action", "reward", "next_obs", "done", "object_id", "extrinsic")
_REQUIRED = ("obs", "action", "reward", "next_obs", "done")
_MASK64 = (1 << 64) - 1


@dataclass
class Batch:
    """A sampled minibatch. ``weights`` are importance weights (ones for uniform and the report's PER)."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray
    object_id: np.ndarray
    indices: np.ndarray
    weights: np.ndarray
    extrinsic: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.indices.shape[0])


def _rng_state_to_array(rng: np.random.Generator) -> np.ndarray:
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise ValueError(f"only PCG64 RNG state can be saved, got {st['bit_generator']}")
    s, inc = st["state"]["state"], st["state"]["inc"]
    return np.array(
        [s >> 64, s & _MASK64, inc >> 64, inc & _MASK64, st["has_uint32"], st["uinteger"]], dtype=np.uint64
    )


def _rng_state_from_array(arr: np.ndarray) -> dict:
    a = [int(x) for x in np.asarray(arr, dtype=np.uint64).reshape(-1)]
    if len(a) != 6:
        raise ValueError(f"rng_state must have 6 entries, got {len(a)}")
    return {
        "bit_generator": "PCG64",
        "state": {"state": (a[0] << 64) | a[1], "inc": (a[2] << 64) | a[3]},
        "has_uint32": a[4],
        "uinteger": a[5],
    }


class ReplayBuffer:
    """Uniform ring buffer over preallocated numpy arrays; when full the oldest slots are overwritten."""

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        action_shape: tuple[int, ...] = (),
        action_dtype: type | np.dtype = np.float32,
        seed: int | None = None,
        store_extrinsic: bool = False,
    ) -> None:
        if int(capacity) < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if int(obs_dim) < 1:
            raise ValueError(f"obs_dim must be >= 1, got {obs_dim}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.action_shape = tuple(int(d) for d in action_shape)
        self.action_dtype = np.dtype(action_dtype)
        if self.action_dtype.kind not in "fiu":
            raise ValueError(f"action_dtype must be a float or integer dtype, got {self.action_dtype}")
        self.store_extrinsic = bool(store_extrinsic)
        self.rng = np.random.default_rng(seed)

        c = self.capacity
        self._data: dict[str, np.ndarray] = {
            "obs": np.zeros((c, self.obs_dim), dtype=np.float32),
            "action": np.zeros((c, *self.action_shape), dtype=self.action_dtype),
            "reward": np.zeros(c, dtype=np.float32),
            "next_obs": np.zeros((c, self.obs_dim), dtype=np.float32),
            "done": np.zeros(c, dtype=np.float32),
            "object_id": np.full(c, -1, dtype=np.int64),
        }
        if self.store_extrinsic:
            self._data["extrinsic"] = np.zeros(c, dtype=np.float32)
        self._ptr = 0  # next slot to write
        self._size = 0

    def __len__(self) -> int:
        return self._size

    # ------------------------------------------------------------------------------------------ adding
    def add_batch(self, batch: Mapping[str, np.ndarray]) -> np.ndarray:
        """Append n transitions (dict of arrays with leading dim n); returns the slots written.

        Required keys: obs, action, reward, next_obs, done; optional: object_id, and extrinsic (required
        when the buffer stores it). If n > capacity only the last ``capacity`` rows are kept.
        """
        arrays = self._validate(batch)
        return self._write(arrays)

    def _validate(self, batch: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        if not isinstance(batch, Mapping):
            raise ValueError(f"add_batch expects a dict of arrays, got {type(batch).__name__}")
        unknown = set(batch) - set(_FIELDS)
        if unknown:
            raise ValueError(f"add_batch: unknown keys {sorted(unknown)}; allowed: {list(_FIELDS)}")
        missing = [k for k in _REQUIRED if k not in batch]
        if missing:
            raise ValueError(f"add_batch: missing keys {missing}")
        if self.store_extrinsic and "extrinsic" not in batch:
            raise ValueError("add_batch: 'extrinsic' is missing (the buffer has store_extrinsic=True)")
        if not self.store_extrinsic and "extrinsic" in batch:
            raise ValueError("add_batch: got 'extrinsic' but the buffer was built with store_extrinsic=False")

        if np.ndim(batch["reward"]) != 1:
            raise ValueError(f"add_batch: 'reward' must be 1-D (n,), got shape {np.shape(batch['reward'])}")
        n = int(np.shape(batch["reward"])[0])
        out: dict[str, np.ndarray] = {}
        for key in _FIELDS:
            if key not in batch:
                continue
            target = self._data[key]
            arr = np.asarray(batch[key])
            want = (n, *target.shape[1:])
            if arr.shape != want:
                raise ValueError(f"add_batch: '{key}' has shape {arr.shape}, expected {want}")
            if not np.can_cast(arr.dtype, target.dtype, casting="same_kind"):
                raise ValueError(f"add_batch: '{key}' has dtype {arr.dtype}, cannot store as {target.dtype}")
            if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
                raise ValueError(f"add_batch: '{key}' contains NaN or inf")
            out[key] = arr
        if "object_id" not in out:
            out["object_id"] = np.full(n, -1, dtype=np.int64)
        return out

    def _write(self, arrays: dict[str, np.ndarray]) -> np.ndarray:
        n = arrays["reward"].shape[0]
        keep = min(n, self.capacity)
        # Same slots as adding the rows one by one: only the last `keep` rows survive.
        idx = (self._ptr + (n - keep) + np.arange(keep)) % self.capacity
        for key, arr in arrays.items():
            self._data[key][idx] = arr[n - keep :]
        self._ptr = int((self._ptr + n) % self.capacity)
        self._size = min(self._size + keep, self.capacity)
        return idx

    # ---------------------------------------------------------------------------------------- sampling
    def sample(self, batch_size: int) -> Batch:
        """Uniform sample with replacement; weights are ones."""
        self._check_sample(batch_size)
        idx = self.rng.integers(0, self._size, size=int(batch_size))
        return self._gather(idx, np.ones(int(batch_size), dtype=np.float32))

    def _check_sample(self, batch_size: int) -> None:
        if self._size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")

    def _gather(self, idx: np.ndarray, weights: np.ndarray) -> Batch:
        d = self._data
        return Batch(
            obs=d["obs"][idx],
            action=d["action"][idx],
            reward=d["reward"][idx],
            next_obs=d["next_obs"][idx],
            done=d["done"][idx],
            object_id=d["object_id"][idx],
            indices=idx.astype(np.int64, copy=False),
            weights=weights,
            extrinsic=d["extrinsic"][idx] if self.store_extrinsic else None,
        )

    # ------------------------------------------------------------------------------ access (GER refit)
    def as_dict(self) -> dict[str, np.ndarray]:
        """Read-only views of the stored transitions (slot order, not time order once wrapped)."""
        views = {}
        for key, arr in self._data.items():
            v = arr[: self._size]
            v.flags.writeable = False
            views[key] = v
        return views

    def set_extrinsic(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Overwrite the GER term of stored transitions (after a refit: GER from scratch, report §7)."""
        if not self.store_extrinsic:
            raise ValueError("set_extrinsic: buffer was built with store_extrinsic=False")
        idx = self._check_stored_indices(indices)
        vals = np.asarray(values, dtype=np.float32).reshape(-1)
        if vals.shape != idx.shape:
            raise ValueError(f"set_extrinsic: {idx.size} indices but {vals.size} values")
        if not np.all(np.isfinite(vals)):
            raise ValueError("set_extrinsic: values contain NaN or inf")
        self._data["extrinsic"][idx] = vals

    def _check_stored_indices(self, indices: np.ndarray) -> np.ndarray:
        idx = np.asarray(indices).reshape(-1)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"indices must be integers, got dtype {idx.dtype}")
        idx = idx.astype(np.int64, copy=False)
        if idx.size and (idx.min() < 0 or idx.max() >= self._size):
            raise ValueError(f"indices must lie in [0, {self._size}) (stored transitions)")
        return idx

    # ----------------------------------------------------------------------------------- checkpointing
    def state_dict(self) -> dict[str, np.ndarray]:
        """Stored transitions, ring pointer and RNG state, as numpy arrays only (safetensors-ready)."""
        state = {key: arr[: self._size].copy() for key, arr in self._data.items()}
        state["ptr"] = np.array(self._ptr, dtype=np.int64)
        state["size"] = np.array(self._size, dtype=np.int64)
        state["capacity"] = np.array(self.capacity, dtype=np.int64)
        state["rng_state"] = _rng_state_to_array(self.rng)
        return state

    def _state_keys(self) -> set[str]:
        return set(self._data) | {"ptr", "size", "capacity", "rng_state"}

    def _check_keys(self, state: Mapping[str, np.ndarray]) -> None:
        keys, want = set(state), self._state_keys()
        if keys != want:
            raise ValueError(
                f"load_state_dict: keys differ: missing {sorted(want - keys)}, "
                f"unexpected {sorted(keys - want)}"
            )

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore from ``state_dict()``; the buffer must have been built with the same configuration, or with a
        larger capacity while the saved one had not yet wrapped (its rows in insertion order: growing it then
        loses nothing and changes no sample)."""
        self._check_keys(state)
        saved_capacity, size, ptr = int(state["capacity"]), int(state["size"]), int(state["ptr"])
        grows = saved_capacity < self.capacity and size < saved_capacity and ptr == size
        if saved_capacity != self.capacity and not grows:
            raise ValueError(
                f"load_state_dict: saved capacity {saved_capacity} != buffer's {self.capacity} (a buffer may grow "
                f"only before it is full; this one holds {size} of {saved_capacity})"
            )
        if not (0 <= size <= self.capacity and 0 <= ptr < self.capacity):
            raise ValueError(f"load_state_dict: bad size {size} / ptr {ptr} for capacity {self.capacity}")
        for key, arr in self._data.items():
            src = np.asarray(state[key])
            want = (size, *arr.shape[1:])
            if src.shape != want or src.dtype != arr.dtype:
                raise ValueError(
                    f"load_state_dict: '{key}' is {src.shape} {src.dtype}, expected {want} {arr.dtype}"
                )
        for key, arr in self._data.items():
            arr[:size] = state[key]
            arr[size:] = -1 if key == "object_id" else 0
        self._size, self._ptr = size, ptr
        self.rng.bit_generator.state = _rng_state_from_array(state["rng_state"])


class PrioritizedReplayBuffer(ReplayBuffer):
    """Proportional PER over a ``SumTree``: the report's scheme (§4.2) or Schaul et al.'s (see module doc)."""

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        action_shape: tuple[int, ...] = (),
        action_dtype: type | np.dtype = np.float32,
        seed: int | None = None,
        store_extrinsic: bool = False,
        *,
        scheme: str = "report",
        alpha: float | None = None,
        beta0: float = 0.4,
        beta_steps: int = 100_000,
        epsilon: float = 0.01,
        error_bound: float | None = None,
    ) -> None:
        super().__init__(capacity, obs_dim, action_shape, action_dtype, seed, store_extrinsic)
        if scheme not in ("report", "schaul"):
            raise ValueError(f"scheme must be 'report' or 'schaul', got {scheme!r}")
        self.scheme = scheme
        self.alpha = float(alpha if alpha is not None else (0.4 if scheme == "report" else 0.6))
        if not (np.isfinite(self.alpha) and self.alpha >= 0):
            raise ValueError(f"alpha must be finite and >= 0, got {alpha}")
        if not epsilon > 0:
            raise ValueError(f"epsilon must be > 0 (it keeps every priority above zero), got {epsilon}")
        self.epsilon = float(epsilon)
        # report: error_bound 1.0 (2.0 with GER); schaul: no bound unless asked for.
        bound = error_bound if error_bound is not None else (1.0 if scheme == "report" else np.inf)
        if not bound >= self.epsilon:
            raise ValueError(f"error_bound must be >= epsilon ({self.epsilon}), got {error_bound}")
        self.error_bound = float(bound)
        if not 0.0 <= beta0 <= 1.0:
            raise ValueError(f"beta0 must lie in [0, 1], got {beta0}")
        if int(beta_steps) < 1:
            raise ValueError(f"beta_steps must be >= 1, got {beta_steps}")
        self.beta0 = float(beta0)
        self.beta_steps = int(beta_steps)

        self.tree = SumTree(self.capacity)  # leaves hold pr^alpha
        self._priority = np.zeros(self.capacity, dtype=np.float64)  # raw pr, the saved state
        self._max_priority = 1.0  # Schaul: new transitions enter at the max priority seen so far
        self._num_samples = 0  # sample() calls, drives the beta schedule

    # ----------------------------------------------------------------------------------------- adding
    def add_batch(
        self,
        batch: Mapping[str, np.ndarray],
        priority: np.ndarray | None = None,
        burn_in: bool = False,
    ) -> np.ndarray:
        """Append transitions with their priorities; returns the slots written.

        ``burn_in=True``: priority = reward (+ extrinsic if stored), report §4.2, so burn-in successes are
        replayed more. ``priority=...``: explicit priorities (e.g. the rewards). Otherwise new transitions get
        1.0 ("report") or the max priority seen so far ("schaul"). All priorities are clipped to
        [epsilon, error_bound]: the epsilon floor keeps reward-0 burn-in failures sampleable.
        """
        arrays = self._validate(batch)
        n = arrays["reward"].shape[0]
        if priority is not None and burn_in:
            raise ValueError("add_batch: give either priority or burn_in=True, not both")
        if priority is not None:
            pr = np.asarray(priority, dtype=np.float64)
            if pr.shape != (n,):
                raise ValueError(f"add_batch: priority has shape {pr.shape}, expected ({n},)")
            if not np.all(np.isfinite(pr)) or np.any(pr < 0):
                raise ValueError("add_batch: priority must be finite and >= 0")
        elif burn_in:
            pr = arrays["reward"].astype(np.float64)
            if self.store_extrinsic:
                pr = pr + arrays["extrinsic"]
            if np.any(pr < 0):
                raise ValueError("add_batch(burn_in=True): rewards must be >= 0 to serve as priorities")
        elif self.scheme == "report":
            pr = np.ones(n, dtype=np.float64)
        else:
            pr = np.full(n, self._max_priority, dtype=np.float64)
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        idx = self._write(arrays)
        self._set_priorities(idx, pr[n - idx.size :])
        return idx

    # ------------------------------------------------------------------------------------- priorities
    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """After a gradient step: pr = min(|TD| + epsilon, error_bound) (report §4.2; Schaul: no bound)."""
        idx = self._check_stored_indices(indices)
        td = np.asarray(td_errors, dtype=np.float64).reshape(-1)
        if td.shape != idx.shape:
            raise ValueError(f"update_priorities: {idx.size} indices but {td.size} TD errors")
        if not np.all(np.isfinite(td)):
            raise ValueError("update_priorities: TD errors contain NaN or inf")
        self._set_priorities(idx, np.abs(td) + self.epsilon)

    def _set_priorities(self, idx: np.ndarray, pr: np.ndarray) -> None:
        pr = np.clip(pr, self.epsilon, self.error_bound)
        self._priority[idx] = pr
        self.tree.update(idx, pr**self.alpha)
        if pr.size:
            self._max_priority = max(self._max_priority, float(pr.max()))

    @property
    def priorities(self) -> np.ndarray:
        """Raw priorities pr_i of the stored transitions (a copy)."""
        return self._priority[: self._size].copy()

    @property
    def max_priority(self) -> float:
        """Largest priority seen so far (what "schaul" gives new transitions)."""
        return self._max_priority

    def probabilities(self) -> np.ndarray:
        """p_i = pr_i^alpha / sum_j pr_j^alpha over stored transitions (O(n); for checks and plots)."""
        leaves = self.tree.leaves[: self._size]
        return leaves / leaves.sum()

    @property
    def beta(self) -> float:
        """Importance exponent for the next ``sample`` call (Schaul: linear from beta0 to 1)."""
        frac = min(1.0, self._num_samples / self.beta_steps)
        return self.beta0 + (1.0 - self.beta0) * frac

    # --------------------------------------------------------------------------------------- sampling
    def sample(self, batch_size: int) -> Batch:
        """Stratified proportional sample; weights are ones ("report") or Schaul's normalised IS weights."""
        self._check_sample(batch_size)
        b = int(batch_size)
        total = self.tree.total
        values = (np.arange(b) + self.rng.random(b)) * (total / b)
        idx = self.tree.find_prefix_sum(np.minimum(values, np.nextafter(total, 0.0)))
        if self.scheme == "schaul":
            beta = self.beta
            leaf = self.tree.get(idx)
            # w_i / max_j w_j = (N p_i)^-beta / (N p_min)^-beta = (p_min / p_i)^beta
            weights = (self.tree.min / leaf) ** beta
            weights = weights.astype(np.float32)
        else:
            weights = np.ones(b, dtype=np.float32)
        self._num_samples += 1
        return self._gather(idx, weights)

    # ---------------------------------------------------------------------------------- checkpointing
    def state_dict(self) -> dict[str, np.ndarray]:
        """Base state plus raw priorities, max priority seen and the beta-schedule counter."""
        state = super().state_dict()
        state["priority"] = self._priority[: self._size].copy()
        state["max_priority"] = np.array(self._max_priority, dtype=np.float64)
        state["num_samples"] = np.array(self._num_samples, dtype=np.int64)
        return state

    def _state_keys(self) -> set[str]:
        return super()._state_keys() | {"priority", "max_priority", "num_samples"}

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore transitions and priorities; the sum tree is rebuilt from the raw priorities in O(n)."""
        self._check_keys(state)
        size = int(state["size"])
        pr = np.asarray(state["priority"], dtype=np.float64)
        if pr.shape != (size,):
            raise ValueError(f"load_state_dict: 'priority' has shape {pr.shape}, expected ({size},)")
        if not np.all(np.isfinite(pr)) or np.any(pr < 0):
            raise ValueError("load_state_dict: 'priority' must be finite and >= 0")
        super().load_state_dict(state)
        self._priority[:] = 0.0
        self._priority[:size] = pr
        self.tree.set_all(self._priority[:size] ** self.alpha)
        self._max_priority = float(state["max_priority"])
        self._num_samples = int(state["num_samples"])
