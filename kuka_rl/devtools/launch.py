"""The node graph as supervised processes (what `ros2 launch` would do with a launch file).

``graph_specs`` builds the specs of the real graph (one learner_node, N sim_node/actor_node pairs in
namespaces /arm0, /arm1, ...) for ``kuka_rl.devtools.supervise.Launcher``; ``launch_graph`` is
``kuka_rl launch``; ``run_node`` is ``kuka_rl run <node>`` (``ros2 run kuka_rl <node>``).
No rclpy import here: the launcher only manages processes.

Private by default (``graph_network``): the launched nodes get ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
and a domain other than 0 (the user's ROS_DOMAIN_ID, else one picked at random and printed, with the
exact environment the topic tools need to reach the graph); ``--discovery subnet`` opens it to the
network on purpose, ``--run-key FILE`` authenticates episodes and weights (kuka_rl.ros.auth).
"""

from __future__ import annotations

import importlib
import os
import secrets
import shutil
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TextIO

from kuka_rl.devtools.ros_domain import domain_id
from kuka_rl.devtools.supervise import Launcher, ProcessSpec
from kuka_rl.ros import auth  # no ROS import
from kuka_rl.ros.contract import EXIT_STALLED
from kuka_rl.run_folder import check_fresh, nearest_existing

DISCOVERY = ("localhost", "subnet")
MAX_ACTORS = 64  # sim/actor pairs on one host (the learner takes max_streams = 128 streams by default)
PICKED_DOMAINS = range(1, 102)  # where Fast DDS's port arithmetic stays clear of the ephemeral ports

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
    warning = exposure_warning(os.environ)
    if warning:
        print(f"kuka_rl run: warning: {warning}", file=sys.stderr)
    main = importlib.import_module(NODES[name]).main
    sys.argv = [name, *args]
    code = main()
    return code if isinstance(code, int) else 0


def exposure_warning(environ: Mapping[str, str]) -> str | None:
    """What ``kuka_rl run`` says when the node would join domain 0 with discovery over the subnet (ROS's
    defaults): every ROS 2 host on the network shares that graph."""
    domain = environ.get("ROS_DOMAIN_ID", "").strip() or "0"
    scope = environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    if domain != "0" or scope in ("LOCALHOST", "OFF"):
        return None
    return ("this node joins ROS_DOMAIN_ID 0 with discovery over the whole subnet: any host on the network can "
            "see it, command the arm, push weights or inject episodes. Set ROS_DOMAIN_ID to another domain (and "
            "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST to stay on this host), or start the graph with kuka_rl "
            "launch, which is private by default (docs/interfaces.md, Security)")


def graph_network(discovery: str = "localhost", environ: Mapping[str, str] | None = None,
                  pick: Callable[[], int] | None = None) -> tuple[dict[str, str], list[str]]:
    """The environment every launched node gets, and the lines the launcher prints about it.

    ``localhost`` (the default): ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and no ROS_STATIC_PEERS, so only
    this host's processes in the domain see the graph; ``subnet``: discovery over the network, on purpose.
    The domain is the user's ROS_DOMAIN_ID unless it is unset or 0, else one of ``PICKED_DOMAINS`` at random.
    """
    if discovery not in DISCOVERY:
        raise ValueError(f"--discovery must be one of {', '.join(DISCOVERY)}, got {discovery!r}")
    environ = os.environ if environ is None else environ
    given = environ.get("ROS_DOMAIN_ID", "").strip()
    domain = domain_id(environ)
    origin = "ROS_DOMAIN_ID"
    if domain == 0:
        domain = (pick or (lambda: secrets.choice(PICKED_DOMAINS)))()
        origin = f"picked at random, ROS_DOMAIN_ID was {'0' if given else 'unset'}"
    env = {"ROS_DOMAIN_ID": str(domain)}
    if discovery == "localhost":
        env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS="")
        tools = f"ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
        lines = [f"private graph: ROS_DOMAIN_ID={domain} ({origin}), discovery on this host only "
                 "(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); --discovery subnet spans hosts"]
    else:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        tools = f"ROS_DOMAIN_ID={domain}"
        lines = [f"graph on ROS_DOMAIN_ID={domain} ({origin}) with discovery over the subnet: any host that joins "
                 f"domain {domain} can command the arms (ee_cmd) and, without --run-key, push weights and inject "
                 "episodes (docs/interfaces.md, Security)"]
    lines.append(f"reach it from another terminal with: {tools} kuka_rl topic list")
    return env, lines


def check_counts(actors: int, episodes: int | None) -> None:
    """``--actors`` and ``--episodes``, before anything starts."""
    if not 1 <= actors <= MAX_ACTORS:
        raise ValueError(f"--actors must be in 1..{MAX_ACTORS} (each is a sim and an actor process on this host), "
                         f"got {actors}")
    if episodes is not None and episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")


def prepare_run_key(path: str | Path, dry_run: bool = False) -> tuple[Path, str]:
    """``--run-key FILE``: the file checked (mode 0600, long enough), or made when missing; its absolute path
    and a line for the launch log. A ``RunKeyError`` (a ValueError) names the file."""
    path = Path(path).absolute()
    if path.exists():
        auth.read_run_key(path)
        return path, f"run key {path}: /episodes and /policy_weights are authenticated (HMAC-SHA256)"
    existing = nearest_existing(path.parent)
    if not existing.is_dir():
        raise ValueError(f"--run-key {str(path)!r} is under {str(existing)!r}, which is a file")
    if dry_run:
        return path, f"run key {path} would be made (mode 0600)"
    auth.make_run_key(path)
    return path, (f"run key {path} made (mode 0600): /episodes and /policy_weights are authenticated; nodes on "
                  "other hosts need a copy (-p run_key_file:=<copy>)")


def namespaced_params_file(config_path: str | Path, out_dir: str | Path) -> Path:
    """A copy of a config file whose node sections also apply in a namespace.

    ROS matches a params-file key ``sim_node:`` only to the node ``/sim_node``, not ``/arm0/sim_node``
    (checked with rclpy Jazzy), so the launcher rewrites each plain node-name key to ``/**/<name>``.
    """
    import yaml

    from kuka_rl.config import load_yaml

    data = load_yaml(Path(config_path).read_text(), f"config file {str(config_path)!r}") or {}
    rewritten = {(key if str(key).startswith("/") else f"/**/{key}"): value for key, value in data.items()}
    path = Path(out_dir) / f"params_{Path(config_path).stem}.yaml"
    path.write_text(yaml.safe_dump(rewritten, sort_keys=False))
    return path


def graph_specs(params_file: str | Path | list[str | Path], actors: int, episodes: int | None = None,
                python: str = sys.executable, config: str | Path | None = None,
                run_dir: str | Path | None = None, seed: int = 0, env: Mapping[str, str] | None = None,
                run_key_file: str | Path | None = None, exit_on_stall: bool = True,
                episode_subscribers: int = 1, learner_params: Mapping[str, Any] | None = None) -> list[ProcessSpec]:
    """One learner_node (required: its exit ends the launch) and ``actors`` sim_node/actor_node pairs,
    pair k in namespace ``/arm<k>``, each started as ``python -m kuka_rl.cli run <node> --ros-args ...``
    with ``--params-file`` for each of ``params_file`` (one file, or the config's layers: base, then the
    method; ROS merges them in order, as ``kuka_rl.config.config_layers``) and, given ``config`` (the
    run's YAML, which the nodes read whole: kuka_rl.ros.params), ``-p config:=<config>``. ``/clock`` is
    global, so only arm0's sim publishes it; ``run_dir`` becomes the learner's ``out`` (checkpoint,
    progress.csv, summary.json). Sim k gets the episode seed ``100 * seed + k``: with one seed for all,
    every pair would replay the same episodes. Every process gets ``env`` (``graph_network``); the
    learner and the actors ``-p run_key_file:=...`` when given; each pair is a restart group: an actor
    that exits stalled (``exit_on_stall``, code ``EXIT_STALLED``) takes its sim down and both respawn; an
    actor that exits 0 (its learner has the budget) is not respawned. A learner that dies (killed, or an
    error other than bad parameters, code 2) is respawned with ``resume:=true``: it continues from its
    checkpoint and episode log, and the actors resend what it had not acknowledged.
    ``learner_params``: more ``-p name:=value`` for the learner (the launch's scripted burn-in file)."""
    check_counts(actors, episodes)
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
    for name, value in (learner_params or {}).items():
        learner_args += ["-p", f"{name}:={_param_text(value)}"]
    key_args = [] if run_key_file is None else ["-p", f"run_key_file:={run_key_file}"]
    actor_args = key_args + (["-p", "exit_on_stall:=true"] if exit_on_stall else []) + (
        ["-p", f"episode_subscribers:={episode_subscribers}"] if episode_subscribers > 1 else [])
    learner_argv = node("learner_node", learner_args + key_args)
    specs = [ProcessSpec("learner_node", learner_argv, required=True, respawn=True, final_codes=(0, 2),
                         respawn_argv=[*learner_argv, "-p", "resume:=true"])]
    for k in range(actors):
        ns = ["-r", f"__ns:=/arm{k}", *params]
        sim_args = ["-p", f"seed:={100 * seed + k}"] + ([] if k == 0 else ["-p", "publish_clock:=false"])
        specs.append(ProcessSpec(f"arm{k}/sim_node", node("sim_node", ns + sim_args), respawn=True, group=f"arm{k}"))
        specs.append(ProcessSpec(f"arm{k}/actor_node", node("actor_node", ns + actor_args), respawn=True,
                                 group=f"arm{k}", restart_group_on=(EXIT_STALLED,), final_codes=(0,)))
    for spec in specs:
        spec.env = dict(env) if env is not None else None
    return specs


def check_resume(out_dir: Path, resume: bool) -> None:
    """A run directory is continued only on purpose: relaunching on it would restart the learner's counters
    and progress.csv from zero."""
    check_fresh(out_dir, resume)
    if resume and not (out_dir / "checkpoint").is_dir():
        raise ValueError(f"--resume: no checkpoint in --out {str(out_dir)!r}")


def _param_text(value: Any) -> str:
    """A ``-p name:=value`` value as ROS reads it back: YAML booleans, the rest as text."""
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


def check_run_dir(path: str | Path, create: bool = True) -> Path:
    """``--out`` before any node starts: a directory this process can write in (created if missing, unless
    ``create`` is false), else ``ValueError`` naming ``--out``, so a bad path fails at once, not in the learner."""
    path = Path(path).absolute()
    if path.exists() and not path.is_dir():
        raise ValueError(f"--out {str(path)!r} is a file, not a directory")
    existing = nearest_existing(path)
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
    refuse the folder), stopped with the others (SIGINT: it closes the bag). The nodes start once it has
    subscribed (``ready_line``), so it hears the first episode too."""
    from kuka_rl.devtools.bag import READY_LINE

    return ProcessSpec("bag_recorder", [python, "-m", "kuka_rl.cli", "bag", "record", "-o", str(bag_dir),
                                        *record_topics(actors)], env=env, ready_line=READY_LINE)


def launch_graph(config_path: str | Path, actors: int = 1, episodes: int | None = None, dry_run: bool = False,
                 out: TextIO | None = None, run_dir: str | Path | None = None, record: bool = False,
                 discovery: str = "localhost", run_key: str | Path | None = None, resume: bool = False,
                 **launcher_kwargs: Any) -> int:
    """``kuka_rl launch``: validates the flags, the config and ``--out``, then runs the graph until the learner
    exits; ``record``: a bag of the run in ``<out>/bag`` (``recorder_spec``), started first. ``discovery`` and
    ``run_key``: ``graph_network`` and ``prepare_run_key``; what they chose is printed first. ``resume``: the
    learner continues from ``<out>/checkpoint``; without it an ``--out`` that holds a run is refused."""
    from kuka_rl.config import NODE_PARAMS, config_layers, load_config
    from kuka_rl.training.evaluate import SCRIPTED_BURN_IN_FILE, prepare_scripted_burn_in

    check_counts(actors, episodes)
    overrides = {"learner_node.episodes": episodes} if episodes is not None else None
    config = load_config(config_path, overrides)  # a bad file fails here, naming the key, before anything starts
    out_dir = check_run_dir(run_dir if run_dir is not None else NODE_PARAMS["learner_node"]().out,
                            create=not dry_run)
    check_resume(out_dir, resume)
    bag_dir = out_dir / "bag"
    if record and bag_dir.exists() and (not bag_dir.is_dir() or any(bag_dir.iterdir())):
        raise ValueError(f"--record: {str(bag_dir)!r} already holds a bag; choose another --out or remove it")
    if not dry_run:
        from kuka_rl.checkpoint import remove_stale_temp_files  # what a learner killed while saving left

        for directory in (out_dir, out_dir / "checkpoint"):
            remove_stale_temp_files(directory)
    network, notices = graph_network(discovery)
    key_path = None
    if run_key is not None:  # before the burn-in: a bad key file fails at once, not minutes later
        key_path, key_notice = prepare_run_key(run_key, dry_run)
        notices.append(key_notice)
    elif discovery == "subnet":
        notices.append("no --run-key: episodes and weights from any host in the domain are accepted")
    learner_params: dict[str, Any] = {"resume": True} if resume else {}
    if config.learner.burn_in_scripted and not resume:  # a resumed learner restores its buffer instead
        if dry_run:
            notices.append(f"would collect {config.learner.burn_in_transitions} scripted burn-in transitions into "
                           f"{out_dir / SCRIPTED_BURN_IN_FILE} first")
        else:  # here, before the graph (the learner has no simulator), on every core: nothing else runs yet
            burnt = prepare_scripted_burn_in(config, out_dir, workers=os.cpu_count() or 1).learner
            learner_params = {"burn_in_file": burnt.burn_in_file, "burn_in_scripted": False}
    for line in notices:  # a dry run's stdout stays the process list
        print(f"[launch] {line}", file=sys.stderr if dry_run else out, flush=True)
    tmp = tempfile.mkdtemp(prefix="kuka_rl_launch_")
    try:
        specs = graph_specs([namespaced_params_file(layer, tmp) for layer in config_layers(config_path)], actors,
                            episodes,
                            config=Path(config_path).resolve(),
                            run_dir=None if run_dir is None else Path(run_dir).resolve(),
                            seed=config.learner.seed, env=network, run_key_file=key_path,
                            episode_subscribers=2 if record else 1,  # the recorder hears every episode too
                            learner_params=learner_params)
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
