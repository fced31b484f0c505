"""Command-line interface: `kuka_rl <command> ...`.

Commands grow with the project; each validates its flags and fails with a clear message.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the scripted grasp policy and a random policy; print both success rates."""
    from tqdm import tqdm

    from kuka_rl.envs import KukaGraspEnv
    from kuka_rl.envs.scripted import scripted_action

    env = KukaGraspEnv(objects=args.objects, num_objects=args.num_objects)
    rng = np.random.default_rng(args.seed)
    policies = {"scripted": scripted_action, "random": lambda obs: rng.uniform(-1.0, 1.0, 3)}
    results = {}
    for name, policy in policies.items():
        successes, start = 0, time.perf_counter()
        bar = tqdm(range(args.episodes), desc=f"{name:>8}", unit="ep", file=sys.stdout)
        for episode in bar:
            obs, _ = env.reset(seed=args.seed + episode)
            done, reward = False, 0.0
            while not done:
                obs, reward, terminated, truncated, _ = env.step(policy(obs))
                done = terminated or truncated
            successes += int(reward > 0)
            bar.set_postfix(success=f"{successes / (episode + 1):.2f}")
        results[name] = (successes / args.episodes, args.episodes / (time.perf_counter() - start))
    env.close()
    print()
    for name, (rate, speed) in results.items():
        print(f"{name:>8} policy: success {rate:.2f} over {args.episodes} episodes ({speed:.2f} episodes/s)")
    return 0


def _config_overrides(args: argparse.Namespace) -> dict:
    overrides = {}
    if args.seed is not None:
        overrides["learner_node.seed"] = args.seed
    for item in args.set or []:
        key, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--set expects KEY=VALUE (e.g. learner_node.batch_size=32), got {item!r}")
        import yaml

        overrides[key] = yaml.safe_load(text)
    return overrides


def cmd_train(args: argparse.Namespace) -> int:
    """Train a method from its config file; `--resume` continues the run in --out from its checkpoint."""
    from pathlib import Path

    from kuka_rl.config import load_config
    from kuka_rl.training import train

    config = load_config(args.config, _config_overrides(args))  # fails here, before any training
    out = Path(args.out) if args.out else Path("runs") / config.learner.method
    if args.resume and not (out / "checkpoint").exists():
        raise ValueError(f"--resume: no checkpoint in {str(out)!r}")
    if not args.resume and (out / "checkpoint").exists():
        raise ValueError(f"{str(out)!r} already holds a run; pass --resume to continue it or choose another --out")
    if args.resume:
        print(f"resuming {out}: the run's saved config is used (--config, --seed and --set are not applied); "
              "--episodes counts episodes to add", file=sys.stderr)
    result = train(config, out, episodes=args.episodes, resume=args.resume)
    print(f"{config.learner.method}: {result.episodes} episodes, {result.env_steps} env steps, "
          f"{result.updates} updates; success {result.success_rate:.3f} this session; run in {result.out}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Greedy evaluation of a checkpoint: success rate, Wilson 95 % interval, per-object success."""
    from kuka_rl.training import evaluate

    result = evaluate(args.checkpoint, split=args.split, episodes=args.episodes, seed=args.seed)
    print(result.report())
    return 0


def cmd_burn_in(args: argparse.Namespace) -> int:
    """Collect transitions with a trained agent into a burn-in file (report section 4.4)."""
    from kuka_rl.training import collect_burn_in

    summary = collect_burn_in(args.checkpoint, args.transitions, args.out, explore=args.explore, seed=args.seed)
    print(f"burn-in: {summary['transitions']} transitions from {summary['episodes']} episodes "
          f"({summary['successes']} successes) saved to {args.out}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """Report figures from run directories' progress.csv."""
    from kuka_rl.plots import plot_runs

    for path in plot_runs(args.runs, args.out, window=args.window):
        print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kuka_rl", description="Kuka grasping: train, evaluate, run nodes.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="scripted vs random grasping in KukaGraspEnv")
    demo.add_argument("--episodes", type=_positive_int, default=30)
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--objects", default="default", help="default | train | test")
    demo.add_argument("--num-objects", type=_positive_int, default=1)
    demo.set_defaults(func=cmd_demo)

    tr = sub.add_parser("train", help="train a method from config/<method>.yaml")
    tr.add_argument("--config", required=True, help="YAML params file, e.g. config/ddpg_per_ger.yaml")
    tr.add_argument("--episodes", type=_positive_int, default=None,
                    help="episodes to run now (default: up to learner_node.episodes in total)")
    tr.add_argument("--seed", type=int, default=None, help="overrides learner_node.seed")
    tr.add_argument("--out", default=None, help="run directory (default runs/<method>)")
    tr.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    tr.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a config key, e.g. learner_node.batch_size=32 (repeatable)")
    tr.set_defaults(func=cmd_train)

    ev = sub.add_parser("evaluate", help="evaluate a checkpoint without exploration")
    ev.add_argument("--checkpoint", required=True, help="checkpoint directory or run directory")
    ev.add_argument("--split", default="test", choices=["train", "test", "default"])
    ev.add_argument("--episodes", type=_positive_int, default=100)
    ev.add_argument("--seed", type=int, default=0)
    ev.set_defaults(func=cmd_evaluate)

    bi = sub.add_parser("burn-in", help="collect a trained agent's transitions into a burn-in file")
    bi.add_argument("--checkpoint", required=True)
    bi.add_argument("--transitions", type=_positive_int, default=10_000)
    bi.add_argument("--out", required=True, help="output file (.safetensors)")
    bi.add_argument("--explore", action="store_true", help="act with exploration noise")
    bi.add_argument("--seed", type=int, default=0)
    bi.set_defaults(func=cmd_burn_in)

    pl = sub.add_parser("plot", help="report figures from run directories")
    pl.add_argument("runs", nargs="+", help="run directories holding progress.csv")
    pl.add_argument("--out", default="plots", help="output directory for PNG files")
    pl.add_argument("--window", type=_positive_int, default=100, help="moving-average window in episodes")
    pl.set_defaults(func=cmd_plot)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as error:
        parser.exit(2, f"kuka_rl {args.command}: error: {error}\n")
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
