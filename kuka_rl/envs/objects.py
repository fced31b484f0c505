"""The object catalogue: PyBullet's 1000 `random_urdfs`, split as the stock env splits them.

The stock `KukaDiverseObjectEnv` draws test objects from folders ending in 0 (`*0/`) and training
objects from the rest (`*[1-9]/`). An object's id here is its folder number (`random_urdfs/017` -> 17),
stable across runs and machines, so per-object statistics (report Fig. 2) can be compared.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence

import numpy as np

NUM_RANDOM_URDFS = 1000
#: The report trains on a small fixed set; these are the first ten training-split ids.
DEFAULT_OBJECT_IDS: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7, 8, 9, 11)
OBJECT_SETS = ("default", "train100", "train", "mix", "mix_flat", "test")
#: "train100": the first 100 training-split ids (1..111 without the tens), the ten default ones among them: more
#: shapes to learn from than the report's ten, each still seen often within a short budget
TRAIN100_SIZE = 100
#: "mix": the 900 training-split objects, drawn so that the ten default ones make up this share of the episodes:
#: the split's shapes for objects never seen, the ten as often as in half a run on the report's set
MIX_DEFAULT_SHARE = 0.5
#: "mix_flat": the mix with each other object whose mesh box's smallest side is at most FLAT_SIDE_M listed
#: FLAT_DRAW_WEIGHT times: flat objects (lying on their largest face, about 3 cm tall) are the ones a policy
#: trained on the mix misses most on the training split's other objects (bench/misses_by_shape.py)
FLAT_SIDE_M = 0.032
FLAT_DRAW_WEIGHT = 3
#: the sets a policy selection may validate on: never the held-out one ("test")
VALIDATION_SPLITS = tuple(s for s in OBJECT_SETS if s != "test")


def is_test_object(object_id: int) -> bool:
    """True for the held-out split: folders whose number ends in 0."""
    return object_id % 10 == 0


def train_split_ids() -> tuple[int, ...]:
    return tuple(i for i in range(NUM_RANDOM_URDFS) if not is_test_object(i))


def held_out_ids() -> tuple[int, ...]:
    """The held-out objects (not named test_*: pytest would collect it)."""
    return tuple(i for i in range(NUM_RANDOM_URDFS) if is_test_object(i))


def object_urdf_path(object_id: int, data_path: str | None = None) -> str:
    if data_path is None:
        import pybullet_data  # only the simulator needs the files

        data_path = pybullet_data.getDataPath()
    root = data_path
    return os.path.join(root, "random_urdfs", f"{object_id:03d}", f"{object_id:03d}.urdf")


#: Every `random_urdfs` object's URDF scales its mesh by this (collision and visual, origin at the base).
MESH_SCALE = 0.015


def object_mesh_vertices(object_id: int, data_path: str | None = None) -> np.ndarray:
    """The object's mesh vertices (N x 3, metres, in its base frame): what its footprint is fitted to."""
    obj_path = object_urdf_path(object_id, data_path)[: -len(".urdf")] + ".obj"
    with open(obj_path, encoding="ascii") as handle:
        rows = [line.split()[1:4] for line in handle if line.startswith("v ")]
    return np.asarray(rows, dtype=np.float64) * MESH_SCALE


def resolve_object_ids(objects: str | Sequence[int]) -> tuple[int, ...]:
    """Turn an object-set name or an explicit id list into validated ids.

    An explicit list is a *training* set, so held-out ids are refused: evaluation on them goes
    through `objects="test"`, which keeps the split honest.
    """
    if isinstance(objects, str):
        if objects == "default":
            return DEFAULT_OBJECT_IDS
        if objects in ("train", "mix", "mix_flat"):
            return train_split_ids()
        if objects == "train100":
            return train_split_ids()[:TRAIN100_SIZE]
        if objects == "test":
            return held_out_ids()
        raise ValueError(f"unknown object set {objects!r}: expected one of {OBJECT_SETS} or a list of ids")
    ids = tuple(objects)
    if not ids:
        raise ValueError("object list is empty")
    for object_id in ids:
        if isinstance(object_id, bool) or not isinstance(object_id, int | np.integer):
            raise ValueError(f"object id {object_id!r} is not an integer")
        if not 0 <= int(object_id) < NUM_RANDOM_URDFS:
            raise ValueError(f"unknown object {object_id}: ids are 0..{NUM_RANDOM_URDFS - 1} (random_urdfs)")
        if is_test_object(int(object_id)):
            raise ValueError(
                f"object {object_id} belongs to the held-out test split (ids ending in 0); "
                "use objects='test' to evaluate on it"
            )
    if len(set(ids)) != len(ids):
        raise ValueError(f"object list has duplicates: {sorted(ids)}")
    return tuple(int(i) for i in ids)


@functools.cache
def object_extents(object_id: int, data_path: str | None = None) -> tuple[float, float, float] | None:
    """The object's mesh box sides (m), smallest first; None for a mesh without finite vertices (object 168)."""
    vertices = object_mesh_vertices(object_id, data_path)
    vertices = vertices[np.isfinite(vertices).all(axis=1)]
    if len(vertices) == 0:
        return None
    smallest, middle, largest = np.sort(vertices.max(axis=0) - vertices.min(axis=0))
    return float(smallest), float(middle), float(largest)


def is_flat_object(object_id: int) -> bool:
    extents = object_extents(object_id)
    return extents is not None and extents[0] <= FLAT_SIDE_M


def object_draws(objects: str | Sequence[int]) -> tuple[int, ...]:
    """The ids an episode's object is drawn from, uniformly: the set's ids, each once, except in the mixes.

    "mix" lists the ten default ids often enough that they are ``MIX_DEFAULT_SHARE`` of the draws; "mix_flat"
    also lists each other flat object ``FLAT_DRAW_WEIGHT`` times. The set's members (`resolve_object_ids`) stay
    the 900 of the training split.
    """
    ids = resolve_object_ids(objects)
    if objects not in ("mix", "mix_flat"):
        return ids
    extra_flat = ()
    if objects == "mix_flat":
        flat = tuple(i for i in ids if i not in DEFAULT_OBJECT_IDS and is_flat_object(i))
        extra_flat = flat * (FLAT_DRAW_WEIGHT - 1)
    others = len(ids) - len(DEFAULT_OBJECT_IDS) + len(extra_flat)
    default_draws = round(MIX_DEFAULT_SHARE * others / (1.0 - MIX_DEFAULT_SHARE))
    repeats = default_draws // len(DEFAULT_OBJECT_IDS) - 1  # each default id is in the split once already
    return ids + DEFAULT_OBJECT_IDS * repeats + extra_flat
