"""The node graph as supervised processes (what `ros2 launch` would do with a launch file).

``graph_specs`` builds the specs of the real graph (one learner_node, N sim_node/actor_node pairs in
namespaces /arm0, /arm1, ...) for ``kuka_rl.devtools.supervise.Launcher``; ``launch_graph`` is
``kuka_rl launch``; ``run_node`` is ``kuka_rl run <node>`` (``ros2 run kuka_rl <node>``).
No rclpy import here: the launcher only manages processes.
"""

from __future__ import annotations

import importlib
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any, TextIO

from kuka_rl.devtools.supervise import Launcher, ProcessSpec

NODES: dict[str, str] = {  # executable name -> module whose main() it runs (setup.py's console_scripts)
    "sim_node": "sim_node.sim_node",
    "actor_node": "actor_node.actor_node",
    "learner_node": "learner_node.learner_node",
}


def run_node(name: str, args: list[str]) -> int:
    """``kuka_rl run <node> [--ros-args ...]``: runs the node's ``main()`` as its console script would,
    with ``sys.argv = [<node>, *args]``, so ``rclpy.init()`` sees the ``--ros-args``."""
    if name not in NODES:
        raise ValueError(f"unknown node {name!r}; nodes: {', '.join(NODES)}")
    main = importlib.import_module(NODES[name]).main
    sys.argv = [name, *args]
    code = main()
    return code if isinstance(code, int) else 0


def namespaced_params_file(config_path: str | Path, out_dir: str | Path) -> Path:
    """A copy of a config file whose node sections also apply in a namespace.

    ROS matches a params-file key ``sim_node:`` only to the node ``/sim_node``, not ``/arm0/sim_node``
    (checked with rclpy Jazzy), so the launcher rewrites each plain node-name key to ``/**/<name>``.
    """
    import yaml

    data = yaml.safe_load(Path(config_path).read_text()) or {}
    rewritten = {(key if str(key).startswith("/") else f"/**/{key}"): value for key, value in data.items()}
    path = Path(out_dir) / f"params_{Path(config_path).stem}.yaml"
    path.write_text(yaml.safe_dump(rewritten, sort_keys=False))
    return path


def graph_specs(params_file: str | Path | list[str | Path], actors: int, episodes: int | None = None,
                python: str = sys.executable, config: str | Path | None = None,
                run_dir: str | Path | None = None, seed: int = 0) -> list[ProcessSpec]:
    """One learner_node (required: its exit ends the launch) and ``actors`` sim_node/actor_node pairs,
    pair k in namespace ``/arm<k>``, each started as ``python -m kuka_rl.cli run <node> --ros-args ...``
    with ``--params-file`` for each of ``params_file`` (one file, or the config's layers: base, then the
    method; ROS merges them in order, as ``kuka_rl.config.config_layers``) and, given ``config`` (the
    run's YAML, which the nodes read whole: kuka_rl.ros.params), ``-p config:=<config>``. ``/clock`` is
    global, so only arm0's sim publishes it; ``run_dir`` becomes the learner's ``out`` (checkpoint,
    progress.csv, summary.json). Sim k gets the episode seed ``100 * seed + k``: with one seed for all,
    every pair would replay the same episodes."""
    if actors < 1:
        raise ValueError(f"--actors must be >= 1, got {actors}")
    if episodes is not None and episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    files = [params_file] if isinstance(params_file, str | Path) else params_file
    params = [arg for file in files for arg in ("--params-file", str(file))]
    if config is not None:
        params += ["-p", f"config:={config}"]

    def node(name: str, ros_args: list[str]) -> list[str]:
        return [python, "-m", "kuka_rl.cli", "run", name, "--ros-args", *ros_args]

    learner_args = list(params)
    if episodes is not None:  # after the file: a later -p wins
        learner_args += ["-p", f"episodes:={episodes}"]
    if run_dir is not None:
        learner_args += ["-p", f"out:={run_dir}"]
    specs = [ProcessSpec("learner_node", node("learner_node", learner_args), required=True)]
    for k in range(actors):
        ns = ["-r", f"__ns:=/arm{k}", *params]
        sim_args = ["-p", f"seed:={100 * seed + k}"] + ([] if k == 0 else ["-p", "publish_clock:=false"])
        specs.append(ProcessSpec(f"arm{k}/sim_node", node("sim_node", ns + sim_args), respawn=True))
        specs.append(ProcessSpec(f"arm{k}/actor_node", node("actor_node", ns), respawn=True))
    return specs


def check_run_dir(path: str | Path, create: bool = True) -> Path:
    """``--out`` before any node starts: a directory this process can write in (created if missing, unless
    ``create`` is false), else ``ValueError`` naming ``--out``, so a bad path fails at once, not in the learner."""
    path = Path(path).absolute()
    if path.exists() and not path.is_dir():
        raise ValueError(f"--out {str(path)!r} is a file, not a directory")
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        raise ValueError(f"--out {str(path)!r} is under {str(existing)!r}, which is a file")
    if not create:
        if not os.access(existing, os.W_OK | os.X_OK):
            raise ValueError(f"--out {str(path)!r}: {str(existing)!r} is not writable")
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError as error:
        raise ValueError(f"--out {str(path)!r} cannot be written: {error.strerror or error}") from None
    return path


def record_topics(actors: int) -> list[str]:
    """What ``launch --record`` records, as ``TOPIC:TYPE`` (the recorder subscribes at once, before the nodes
    are up): ``/episodes``, ``/learner/metrics`` and every arm's topics; not the large ``/policy_weights``."""
    from kuka_rl.ros.contract import CONTRACT, EPISODES, LEARNER_METRICS  # no ROS import

    types = {e.name: e.type for e in CONTRACT if e.kind == "topic"}
    arm_topics = [name for name in types if not name.startswith("/")]
    topics = [(EPISODES, types[EPISODES]), (LEARNER_METRICS, types[LEARNER_METRICS])]
    topics += [(f"/arm{k}/{name}", types[name]) for k in range(actors) for name in arm_topics]
    return [f"{name}:{type_name}" for name, type_name in topics]


def recorder_spec(bag_dir: str | Path, actors: int, python: str = sys.executable,
                  env: dict[str, str] | None = None) -> ProcessSpec:
    """``kuka_rl bag record`` of ``record_topics`` into ``bag_dir``: not respawned (a second recorder would
    refuse the folder), stopped with the others (SIGINT: it closes the bag)."""
    return ProcessSpec("bag_recorder", [python, "-m", "kuka_rl.cli", "bag", "record", "-o", str(bag_dir),
                                        *record_topics(actors)], env=env)


def launch_graph(config_path: str | Path, actors: int = 1, episodes: int | None = None, dry_run: bool = False,
                 out: TextIO | None = None, run_dir: str | Path | None = None, record: bool = False,
                 **launcher_kwargs: Any) -> int:
    """``kuka_rl launch``: validates the flags, the config and ``--out``, then runs the graph until the learner
    exits; ``record``: a bag of the run in ``<out>/bag`` (``recorder_spec``), started first."""
    from kuka_rl.config import NODE_PARAMS, config_layers, load_config

    if actors < 1:
        raise ValueError(f"--actors must be >= 1, got {actors}")
    if episodes is not None and episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    overrides = {"learner_node.episodes": episodes} if episodes is not None else None
    config = load_config(config_path, overrides)  # a bad file fails here, naming the key, before anything starts
    out_dir = check_run_dir(run_dir if run_dir is not None else NODE_PARAMS["learner_node"]().out,
                            create=not dry_run)
    bag_dir = out_dir / "bag"
    if record and bag_dir.exists() and (not bag_dir.is_dir() or any(bag_dir.iterdir())):
        raise ValueError(f"--record: {str(bag_dir)!r} already holds a bag; choose another --out or remove it")
    if not dry_run:
        from kuka_rl.checkpoint import remove_stale_temp_files  # what a learner killed while saving left

        for directory in (out_dir, out_dir / "checkpoint"):
            remove_stale_temp_files(directory)
    tmp = tempfile.mkdtemp(prefix="kuka_rl_launch_")
    try:
        specs = graph_specs([namespaced_params_file(layer, tmp) for layer in config_layers(config_path)], actors,
                            episodes,
                            config=Path(config_path).resolve(),
                            run_dir=None if run_dir is None else Path(run_dir).resolve(),
                            seed=config.learner.seed)
        if record:
            specs.insert(0, recorder_spec(bag_dir, actors, env=specs[0].env))  # in the learner's environment
        if dry_run:
            for spec in specs:
                flags = " (required)" if spec.required else " (respawn)" if spec.respawn else ""
                print(f"{spec.name}{flags}: {' '.join(spec.argv)}", file=out)
            return 0
        return Launcher(specs, out=out, **launcher_kwargs).run()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
