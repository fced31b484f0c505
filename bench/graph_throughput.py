"""Episodes per second with learning on: the ROS 2 node graph vs the in-process trainer vs SB3's DDPG.

One run measures, one after the other, on the same machine:

(a) graph: ``kuka_rl launch``'s process set (kuka_rl.devtools.launch.graph_specs + Launcher): one
    learner_node and ``--actors`` sim_node/actor_node pairs over real DDS, on a private ROS_DOMAIN_ID
    with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, until the learner's budget of ``--episodes`` is spent;
(b) in-process: ``--actors`` ``kuka_rl.training.Trainer`` processes in parallel (the trainer has one env,
    so N environments = N trainers, each with its own buffer and ``episodes / N`` episodes): the same
    env-steps and gradient steps in total, spread over the same cores;
(c) Stable-Baselines3 DDPG in one process (collect, train, collect, ... on one core).

All three: config/ddpg.yaml's DDPG ([400, 300], Gaussian noise sigma 1), uniform replay, the same
batch size (``--batch-size``), one gradient step per env step after the same ``--warmup`` env steps,
``--threads`` torch threads per process (OMP_NUM_THREADS too), the same KukaGraspEnv options.

Timing. (a) and (b): each episode's arrival is the modification time of the run's progress.csv when a
poller (every 20 ms) sees its row appear (learner_node and Trainer append one row per episode; the
learner's row is written when it accepts the episode from /episodes). (c): a callback's wall-clock time
at each episode's end. The headline rate counts only episodes with learning on: from the first episode
whose row shows ``updates > 0`` (for (b): the later of the two trainers' starts) to the last episode (for
(b): the earlier of the two trainers' ends, so both run throughout), episodes in that window / its length.
Start-up (processes, DDS discovery, PyBullet) and warm-up are outside it. ``all_eps_per_s`` is first to
last episode. ``achieved_utd`` = gradient steps / env steps in the window (the graph's learner trains on
its own thread; below 1.0 it lags the actors, and its rate is then not at the nominal ratio).

  python bench/graph_throughput.py [--episodes 120] [--actors 2] [--batch-size 64] [--warmup 64]
                                   [--threads 1] [--seed 0] [--only graph,inprocess,sb3] [--json out.json]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config" / "ddpg.yaml"
KINDS = ("graph", "inprocess", "sb3")
WORKER_FLAG = "--inprocess-worker"
POLL_S = 0.02


# ------------------------------------------------------------------------------------------- config


def write_config(path: Path, episodes: int, batch_size: int, warmup: int, seed: int) -> Path:
    """config/ddpg.yaml with the benchmark's learner settings (validated by kuka_rl.config)."""
    from kuka_rl.config import load_config

    data = load_config(CONFIG).to_dict()  # the method file on config/base.yaml, every key written out
    data["learner_node"]["ros__parameters"].update({
        "episodes": episodes, "batch_size": batch_size, "warmup_steps": warmup, "updates_per_step": 1.0,
        "replay": "uniform", "tensorboard": False, "checkpoint_every": 10 * episodes + 1000, "seed": seed,
    })
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    load_config(path)  # fails here, naming the key, if a setting is invalid
    return path


def env_settings(config_path: Path) -> dict[str, Any]:
    return dict(yaml.safe_load(config_path.read_text())["sim_node"]["ros__parameters"])


# ------------------------------------------------------------------------------------ episode clocks


class CsvWatcher(threading.Thread):
    """Polls progress.csv files; records (time, updates, env_steps) of every row as it appears."""

    def __init__(self, paths: list[Path]) -> None:
        super().__init__(daemon=True)
        self.paths = paths
        self.events: list[list[tuple[float, int, int]]] = [[] for _ in paths]
        self._offsets = [0] * len(paths)
        self._header = [False] * len(paths)
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            self.poll()
            self._halt.wait(POLL_S)
        self.poll()

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=5.0)

    def poll(self) -> None:
        for i, path in enumerate(self.paths):
            try:
                stat = path.stat()
                if stat.st_size <= self._offsets[i]:
                    continue
                with path.open("rb") as f:
                    f.seek(self._offsets[i])
                    chunk = f.read()
            except FileNotFoundError:
                continue
            end = chunk.rfind(b"\n") + 1  # whole lines only
            if end == 0:
                continue
            self._offsets[i] += end
            lines = chunk[:end].decode().splitlines()
            if not self._header[i]:
                self._header[i] = True
                self._columns = next(csv.reader([lines[0]]))
                lines = lines[1:]
            for row in csv.DictReader(lines, fieldnames=self._columns):
                self.events[i].append((stat.st_mtime, int(row["updates"]), int(row["env_steps"])))


def window_rate(streams: list[list[tuple[float, int, int]]]) -> dict[str, Any]:
    """Episodes/s while learning is on and every stream runs (see the module doc)."""
    if any(len(s) < 2 for s in streams):
        raise RuntimeError(f"too few episodes recorded ({[len(s) for s in streams]}); raise --episodes")
    starts = []
    for s in streams:
        learning = [t for t, updates, _ in s if updates > 0]
        if not learning:
            raise RuntimeError("learning never started (warm-up longer than the run?); raise --episodes or "
                               "lower --warmup")
        starts.append(learning[0])
    t0, t1 = max(starts), min(s[-1][0] for s in streams)
    if t1 <= t0:
        raise RuntimeError("no episodes with learning on in a common window; raise --episodes")
    count, updates, steps = 0, 0, 0
    for s in streams:
        inside = [e for e in s if t0 <= e[0] <= t1]
        count += sum(1 for e in inside if e[0] > t0)
        if len(inside) >= 2:
            updates += inside[-1][1] - inside[0][1]
            steps += inside[-1][2] - inside[0][2]
    first, last = min(s[0][0] for s in streams), max(s[-1][0] for s in streams)
    total = sum(len(s) for s in streams)
    return {
        "eps_per_s": count / (t1 - t0), "window_episodes": count, "window_s": t1 - t0,
        "all_eps_per_s": (total - 1) / (last - first) if last > first else float("nan"),
        "episodes": total, "achieved_utd": updates / steps if steps else float("nan"),
    }


# ------------------------------------------------------------------------------------------ (a) graph


def ros_child_env(domain_id: int, threads: int) -> dict[str, str]:
    return {
        "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0", "OMP_NUM_THREADS": str(threads),
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
    }


def run_graph(config: Path, work: Path, episodes: int, actors: int, threads: int, domain_id: int,
              timeout: float) -> dict[str, Any]:
    from kuka_rl.devtools.launch import graph_specs, namespaced_params_file
    from kuka_rl.devtools.supervise import Launcher

    out = work / "graph_run"
    specs = graph_specs(namespaced_params_file(config, work), actors, episodes, config=config)
    specs[0].argv += ["-p", f"out:={out}", "-p", f"torch_threads:={threads}"]  # the learner
    env = ros_child_env(domain_id, threads)
    for spec in specs:
        spec.env, spec.cwd = env, str(REPO)
    log_path = work / "graph.log"
    watcher = CsvWatcher([out / "progress.csv"])
    watcher.start()
    with log_path.open("w") as log:
        launcher = Launcher(specs, out=log, sigint_timeout=10.0)
        timer = threading.Timer(timeout, launcher.interrupt)  # never hang: Ctrl-C the graph after --timeout
        timer.start()
        try:
            code = launcher.run()
        finally:
            timer.cancel()
            watcher.stop()
    summary_path = out / "summary.json"
    if code != 0 or not summary_path.exists():
        tail = log_path.read_text(errors="replace")[-3000:]
        raise RuntimeError(f"the graph run failed (launcher exit {code}); its log ends:\n{tail}")
    summary = json.loads(summary_path.read_text())
    result = window_rate(watcher.events)
    result.update({
        "episodes_received": summary["episodes_received"], "episodes_rejected": summary["episodes_rejected"],
        "episodes_missing": summary["episodes_missing"], "updates": summary["updates"],
        "env_steps": summary["env_steps"], "weights_version": summary["weights_version"],
        "actor_streams": len(summary["actors"]),
    })
    return result


# ------------------------------------------------------------------------------------ (b) in-process


def inprocess_worker(argv: list[str]) -> int:
    """``graph_throughput.py --inprocess-worker CONFIG OUT EPISODES SEED THREADS``: one Trainer run."""
    import torch

    from kuka_rl.config import load_config
    from kuka_rl.training.trainer import Trainer

    config_path, out, episodes, seed, threads = argv[0], argv[1], int(argv[2]), int(argv[3]), int(argv[4])
    torch.set_num_threads(threads)
    config = load_config(config_path, {"learner_node.episodes": episodes, "learner_node.seed": seed})
    trainer = Trainer(config, out, progress=False)
    try:
        trainer.train(episodes)
    finally:
        trainer.close()
    return 0


def run_inprocess(config: Path, work: Path, episodes: int, parallel: int, threads: int, seed: int,
                  timeout: float) -> dict[str, Any]:
    shares = [episodes // parallel + (1 if k < episodes % parallel else 0) for k in range(parallel)]
    outs = [work / f"inprocess_{k}" for k in range(parallel)]
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), PYTHONPATH=ros_child_env(0, threads)["PYTHONPATH"])
    watcher = CsvWatcher([o / "progress.csv" for o in outs])
    watcher.start()
    procs = []
    logs = []
    try:
        for k, (out, n) in enumerate(zip(outs, shares, strict=True)):
            log = (work / f"inprocess_{k}.log").open("w")
            logs.append(log)
            procs.append(subprocess.Popen(
                [sys.executable, str(Path(__file__).resolve()), WORKER_FLAG, str(config), str(out), str(n),
                 str(seed + k), str(threads)], env=env, cwd=str(REPO), stdout=log, stderr=subprocess.STDOUT))
        deadline = time.monotonic() + timeout
        for p in procs:
            p.wait(timeout=max(1.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"the in-process trainers did not finish within {timeout:g} s") from None
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for log in logs:
            log.close()
        watcher.stop()
    for k, p in enumerate(procs):
        if p.returncode != 0:
            tail = (work / f"inprocess_{k}.log").read_text(errors="replace")[-3000:]
            raise RuntimeError(f"in-process trainer {k} failed (exit {p.returncode}):\n{tail}")
    result = window_rate(watcher.events)
    result["processes"] = parallel
    return result


# ------------------------------------------------------------------------------------------- (c) SB3


def run_sb3(config: Path, episodes: int, batch_size: int, warmup: int, threads: int, seed: int) -> dict[str, Any]:
    import numpy as np
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    from kuka_rl.config import load_config
    from kuka_rl.training.common import make_env

    torch.set_num_threads(threads)
    cfg = load_config(config)
    agent_params = cfg.learner.agent_params

    class Clock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.events: list[tuple[float, int, int]] = []

        def _on_step(self) -> bool:
            for _ in range(int(np.sum(self.locals["dones"]))):
                self.events.append((time.time(), int(self.model._n_updates), int(self.model.num_timesteps)))
            return len(self.events) < episodes

    env = make_env(cfg)
    dim = env.action_space.shape[0]
    model = DDPG(
        "MlpPolicy", env, buffer_size=cfg.learner.buffer_capacity, batch_size=batch_size, learning_starts=warmup,
        train_freq=1, gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(dim), float(agent_params.get("noise_sigma", 1.0)) * np.ones(dim)),
        policy_kwargs={"net_arch": list(agent_params.get("hidden_sizes", [400, 300]))}, device="cpu", seed=seed,
        verbose=0,
    )
    clock = Clock()
    model.learn(total_timesteps=episodes * (cfg_max_steps() + 1) + warmup, callback=clock)
    env.close()
    return window_rate([clock.events])


def cfg_max_steps() -> int:
    from kuka_rl.envs.kuka_grasp_env import MAX_STEPS

    return MAX_STEPS


# ------------------------------------------------------------------------------------------------ main


def default_domain_id() -> int:
    return 1 + (os.getpid() * 13 + 57) % 101  # 1..101: where Fast DDS's ports stay below the ephemeral range


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=120,
                        help="episodes per measurement, all environments together (default %(default)s)")
    parser.add_argument("--actors", type=int, default=2,
                        help="graph sim/actor pairs = in-process trainer processes (default %(default)s)")
    parser.add_argument("--batch-size", type=int, default=64, help="default %(default)s (config/ddpg.yaml's)")
    parser.add_argument("--warmup", type=int, default=64, help="random env steps before learning (per learner)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per process (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID of the graph (0..101; "
                        "default: derived from the pid)")
    parser.add_argument("--only", default=",".join(KINDS), help="comma-separated subset of " + ",".join(KINDS))
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds each measurement may take")
    parser.add_argument("--keep", default=None, help="keep the run directories and logs here")
    parser.add_argument("--json", default=None, help="write the results here as JSON")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.actors < 1 or args.batch_size < 1 or args.threads < 1:
        parser.error("--episodes, --actors, --batch-size and --threads must be >= 1")
    if args.warmup < 0:
        parser.error("--warmup must be >= 0")
    if args.episodes < 4 * args.actors:
        parser.error(f"--episodes must be >= 4 x --actors ({4 * args.actors}) so every environment has a window")
    if args.timeout <= 0:
        parser.error("--timeout must be > 0")
    if args.domain_id is None:
        args.domain_id = default_domain_id()
    if not 0 <= args.domain_id <= 101:
        parser.error("--domain-id must be in 0..101")
    kinds = [k.strip() for k in args.only.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        parser.error(f"--only takes a comma-separated subset of {','.join(KINDS)}, got {args.only!r}")
    args.kinds = kinds
    return args


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == [WORKER_FLAG]:
        return inprocess_worker(argv[1:])
    args = parse_args(argv)
    work_ctx = tempfile.TemporaryDirectory(prefix="kuka_rl_graph_bench_") if args.keep is None else None
    work = Path(work_ctx.name if work_ctx else args.keep).resolve()
    work.mkdir(parents=True, exist_ok=True)
    config = write_config(work / "ddpg_bench.yaml", args.episodes, args.batch_size, args.warmup, args.seed)
    env = env_settings(config)
    results: dict[str, dict[str, Any]] = {}
    started = time.time()
    load_before = os.getloadavg()
    try:
        for kind in args.kinds:
            t, load = time.time(), os.getloadavg()[0]
            print(f"[{kind}] running {args.episodes} episodes ...", flush=True)
            if kind == "graph":
                results[kind] = run_graph(config, work, args.episodes, args.actors, args.threads, args.domain_id,
                                          args.timeout)
            elif kind == "inprocess":
                results[kind] = run_inprocess(config, work, args.episodes, args.actors, args.threads, args.seed,
                                              args.timeout)
            else:
                results[kind] = run_sb3(config, args.episodes, args.batch_size, args.warmup, args.threads, args.seed)
            r = results[kind]
            r["loadavg_1min_before"], r["wall_s"] = round(load, 2), round(time.time() - t, 1)
            print(f"[{kind}] {r['eps_per_s']:.3f} eps/s with learning on ({r['window_episodes']} episodes in "
                  f"{r['window_s']:.1f} s; first-to-last {r['all_eps_per_s']:.3f} eps/s; achieved "
                  f"updates/step {r['achieved_utd']:.3f}; {r['wall_s']:.0f} s wall, load avg before {load:.2f})",
                  flush=True)
    finally:
        if work_ctx is not None:
            work_ctx.cleanup()
    summary: dict[str, Any] = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus", "python": platform.python_version(),
        "loadavg_before": [round(x, 2) for x in load_before], "loadavg_after": [round(x, 2) for x in os.getloadavg()],
        "episodes": args.episodes, "actors": args.actors, "batch_size": args.batch_size, "warmup": args.warmup,
        "threads": args.threads, "seed": args.seed, "updates_per_step": 1.0, "network": [400, 300],
        "env": env, "timing": "progress.csv row mtimes (graph, in-process), callback time (SB3)",
        "results": results, "wall_s": round(time.time() - started, 1),
    }
    rate = {k: v["eps_per_s"] for k, v in results.items()}
    print(f"\nDDPG on KukaGraspEnv, batch {args.batch_size}, 1 update/step, {args.threads} torch thread(s), "
          f"{os.cpu_count()} cpus, load avg before {load_before[0]:.2f}:")
    for k, v in rate.items():
        print(f"  {k:10s} {v:7.3f} eps/s")
    if "graph" in rate and "inprocess" in rate:
        summary["graph_over_inprocess"] = rate["graph"] / rate["inprocess"]
        print(f"  graph / in-process ({args.actors} trainers): {summary['graph_over_inprocess']:.2f} (target >= 0.9)")
    if "graph" in rate and "sb3" in rate:
        summary["graph_over_sb3"] = rate["graph"] / rate["sb3"]
        print(f"  graph / SB3: {summary['graph_over_sb3']:.2f} (target >= 1.8)")
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
