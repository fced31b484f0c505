"""Stable-Baselines3 TD3 and SAC on the recipe's env, for the side-by-side table in docs/results.md.

What a robot-learning engineer would otherwise pick, on the same terms as the recipe: the env built from the
recipe's config (``KukaGraspEnv``: its features with the object footprint, the height hack, the fast
physics while training), the same training scenes (episode k of seed s resets with the seed kuka_rl's trainer
uses), the same episode budget, one torch thread; evaluated greedily (``deterministic=True``) with
``evaluate_policy`` on the same exact-physics evaluation scenes as ``kuka_rl evaluate``. SB3's own defaults
otherwise (TD3: [400, 300], batch 256, lr 1e-3; SAC: [256, 256], batch 256, lr 3e-4, automatic entropy), with
``learning_starts`` 1,000 random steps (kuka_rl's warm-up) and, for TD3, Gaussian exploration sigma 0.3 (SB3's
TD3 has none by default; 0.3 is what the "show the learning" issue measured at 0.93 / 0.90).

  python bench/sb3_baselines.py --algo td3 --seed 0 [--episodes 1500] [--eval-episodes 200]
      [--config config/recipe.yaml] [--out runs/sb3]

Writes <out>/<algo>/seed<S>/: progress.csv (one row per training episode: success, steps, wall_s, ...),
eval_default.json and eval_test.json (``kuka_rl evaluate --json``'s format), model.zip. A seed whose two
evaluation files exist is skipped (rerun after an interruption).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from kuka_rl.config import load_config  # noqa: E402
from kuka_rl.task import MAX_STEPS  # noqa: E402
from kuka_rl.training.common import episode_seed, make_env  # noqa: E402
from kuka_rl.training.evaluate import evaluate_policy  # noqa: E402

COLUMNS = ("episode", "reward", "success", "object_id", "final_rel_x", "final_rel_y", "intrinsic_reward",
           "extrinsic_reward", "steps", "env_steps", "wall_s")


class TrainingScenes(gym.Wrapper):
    """Episode k resets with ``episode_seed(seed, k)``, as kuka_rl's trainer does: the same scenes for both."""

    def __init__(self, env: gym.Env, seed: int) -> None:
        super().__init__(env)
        self.run_seed, self.episodes = seed, 0

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=episode_seed(self.run_seed, self.episodes), options=options)
        self.episodes += 1
        return obs, info


def make_model(algo: str, env: gym.Env, seed: int):
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    dim = env.action_space.shape[0]
    if algo == "td3":
        return TD3("MlpPolicy", env, learning_starts=1000, seed=seed, device="cpu", verbose=0,
                   action_noise=NormalActionNoise(np.zeros(dim), 0.3 * np.ones(dim)))
    return SAC("MlpPolicy", env, learning_starts=1000, seed=seed, device="cpu", verbose=0)


def train(algo: str, config, seed: int, episodes: int, run: Path):
    from stable_baselines3.common.callbacks import BaseCallback

    env = TrainingScenes(make_env(config), seed)
    model = make_model(algo, env, seed)
    progress = (run / "progress.csv").open("w", newline="")
    writer = csv.DictWriter(progress, fieldnames=COLUMNS)
    writer.writeheader()
    start = time.monotonic()

    class LogEpisodes(BaseCallback):
        """One progress row per finished episode; stops at the budget."""

        def __init__(self) -> None:
            super().__init__()
            self.episode = self.steps = self.env_steps = 0

        def _on_step(self) -> bool:
            self.steps += 1
            self.env_steps += 1
            if not self.locals["dones"][0]:
                return True
            info, reward = self.locals["infos"][0], float(self.locals["rewards"][0])
            self.episode += 1
            writer.writerow({"episode": self.episode, "reward": reward, "success": int(reward > 0),
                             "object_id": info["object_id"], "final_rel_x": info["rel_x"], "final_rel_y": info["rel_y"],
                             "intrinsic_reward": reward, "extrinsic_reward": 0.0, "steps": self.steps,
                             "env_steps": self.env_steps, "wall_s": round(time.monotonic() - start, 3)})
            self.steps = 0
            if self.episode % 100 == 0:
                progress.flush()
                print(f"{algo} seed {seed}: {self.episode}/{episodes} episodes, "
                      f"{time.monotonic() - start:.0f} s", flush=True)
            return self.episode < episodes

    try:
        model.learn(total_timesteps=episodes * MAX_STEPS + 10_000, callback=LogEpisodes())
    finally:
        progress.close()
        env.close()
    model.save(run / "model.zip")
    return model


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=("td3", "sac"), required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=1500)
    parser.add_argument("--eval-episodes", type=int, default=200)
    parser.add_argument("--config", default=str(REPO / "config" / "recipe.yaml"),
                        help="the env (features, physics) comes from this config's sim_node section")
    parser.add_argument("--out", default=str(REPO / "runs" / "sb3"))
    args = parser.parse_args(argv)
    if args.seed < 0 or args.episodes < 1 or args.eval_episodes < 1:
        parser.error("--seed must be >= 0, --episodes and --eval-episodes >= 1")
    torch.set_num_threads(1)
    config = load_config(args.config)
    run = Path(args.out) / args.algo / f"seed{args.seed}"
    evals = {split: run / f"eval_{split}.json" for split in ("default", "test")}
    if all(path.exists() for path in evals.values()):
        print(f"{run}: done already (both evaluation files exist)")
        return 0
    run.mkdir(parents=True, exist_ok=True)
    model = train(args.algo, config, args.seed, args.episodes, run)
    for split, path in evals.items():
        result = evaluate_policy(config, lambda obs: model.predict(obs, deterministic=True)[0], split,
                                 args.eval_episodes, trained_episodes=args.episodes)
        path.write_text(json.dumps({"checkpoint": str(run / "model.zip"), "split": split, "seed": 0,
                                    **result.to_dict()}, indent=1))
        print(f"{args.algo} seed {args.seed} {split}: {result.report().splitlines()[0]}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
