"""Replay: ring buffer, prioritized replay (report §4.2 and Schaul et al.), sum tree, HER (report §4.3)."""

from kuka_rl.replay.buffers import Batch, PrioritizedReplayBuffer, ReplayBuffer
from kuka_rl.replay.her import (
    GOAL_FEATURES_3D,
    GOAL_FEATURES_HEIGHT_HACK,
    episode_achieved_goals,
    goal_conditioned,
    goal_feature_names,
    relabel_episode,
)
from kuka_rl.replay.sum_tree import SumTree

__all__ = [
    "GOAL_FEATURES_3D",
    "GOAL_FEATURES_HEIGHT_HACK",
    "Batch",
    "PrioritizedReplayBuffer",
    "ReplayBuffer",
    "SumTree",
    "episode_achieved_goals",
    "goal_conditioned",
    "goal_feature_names",
    "relabel_episode",
]
