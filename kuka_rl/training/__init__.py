"""Training: the learner (run state), the in-process trainer, rollouts, evaluation and burn-in collection."""

from kuka_rl.training.evaluate import EvalResult, collect_burn_in, collect_scripted_burn_in, evaluate
from kuka_rl.training.trainer import CSV_COLUMNS, Trainer, TrainResult, train

__all__ = ["CSV_COLUMNS", "EvalResult", "TrainResult", "Trainer", "collect_burn_in", "collect_scripted_burn_in",
           "evaluate", "train"]
