"""Command-line interface: `kuka_rl <command> ...`.

Commands grow with the project; each validates its flags and fails with a clear message.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kuka_rl.envs.objects import OBJECT_SETS, VALIDATION_SPLITS
from kuka_rl.envs.physics import PHYSICS_NAMES
from kuka_rl.run_folder import nearest_existing
from kuka_rl.stop_signals import stop_on_signals

if TYPE_CHECKING:
    from kuka_rl.video import VideoRecorder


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
    from kuka_rl.training.episode import rollout

    recorder = _video_recorder(args)  # checked before any episode runs
    env = KukaGraspEnv(objects=args.objects, num_objects=args.num_objects, include_object_footprint=args.footprint)
    rng = np.random.default_rng(args.seed)
    policies = {"scripted": lambda obs: scripted_action(obs, True, env.feature_names),
                "random": lambda obs: rng.uniform(-1.0, 1.0, 3)}
    results = {}
    for name, policy in policies.items():
        run = recorder.rollout if recorder is not None and name == "scripted" else rollout
        successes, start = 0, time.perf_counter()
        bar = tqdm(range(args.episodes), desc=f"{name:>8}", unit="ep", file=sys.stdout)
        for episode in bar:
            successes += int(run(env, policy, seed=args.seed + episode)[0].success)
            bar.set_postfix(success=f"{successes / (episode + 1):.2f}")
        results[name] = (successes / args.episodes, args.episodes / (time.perf_counter() - start))
    env.close()
    print()
    for name, (rate, speed) in results.items():
        print(f"{name:>8} policy: success {rate:.2f} over {args.episodes} episodes ({speed:.2f} episodes/s)")
    _save_video(recorder)
    return 0


def _video_recorder(args: argparse.Namespace) -> VideoRecorder | None:
    """The ``--video`` recorder (None without it); a bad FILE or option fails here, before any episode."""
    options = {"--video-episodes": args.video_episodes, "--video-size": args.video_size,
               "--frames-per-action": args.frames_per_action, "--video-fps": args.video_fps}
    if args.video is None:
        given = [flag for flag, value in options.items() if value is not None]
        if given:
            raise ValueError(f"{', '.join(given)} needs --video FILE")
        return None
    from dataclasses import replace

    from kuka_rl.video import VideoRecorder, VideoSettings

    chosen = {"episodes": args.video_episodes, "size": args.video_size,
              "frames_per_action": args.frames_per_action, "fps": args.video_fps}
    settings = VideoSettings(**{key: value for key, value in chosen.items() if value is not None})
    if args.video_episodes is None:
        settings = replace(settings, episodes=min(settings.episodes, args.episodes))
    elif args.video_episodes > args.episodes:
        raise ValueError(f"--video-episodes {args.video_episodes} is more than --episodes {args.episodes}")
    return VideoRecorder(args.video, settings)


def _save_video(recorder: VideoRecorder | None) -> None:
    if recorder is not None:
        path = recorder.save()
        episodes = recorder.episodes_recorded
        print(f"wrote {path} ({episodes} episode{'s' * (episodes != 1)}, {len(recorder.frames)} frames, "
              f"{path.stat().st_size / 1e3:.0f} kB)")


def _frame_size(text: str) -> tuple[int, int]:
    from kuka_rl.video import VideoError, VideoSettings, parse_frame_size

    try:
        size = parse_frame_size(text)
        VideoSettings(size=size)
    except VideoError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return size


def _add_video_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--video", default=None, metavar="FILE",
                        help=f"also record {what} to FILE (.gif or .mp4), rendered headless on the CPU")
    parser.add_argument("--video-episodes", type=_positive_int, default=None, metavar="N",
                        help="episodes recorded, the first N (default 3, or all if fewer)")
    parser.add_argument("--video-size", type=_frame_size, default=None, metavar="WxH",
                        help="frame size in pixels (default 320x240)")
    parser.add_argument("--frames-per-action", type=_positive_int, default=None, metavar="K",
                        help="frames while each action's 80 physics steps run, and as often during the grasp "
                             "(1-80, default 2)")
    parser.add_argument("--video-fps", type=_positive_int, default=None, metavar="FPS",
                        help="frames per second of the file (1-50: a GIF plays no faster; default 10)")


def _config_overrides(args: argparse.Namespace) -> dict:
    overrides = {}
    if args.seed is not None:
        overrides["learner_node.seed"] = args.seed
    for item in args.set or []:
        key, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--set expects KEY=VALUE (e.g. learner_node.batch_size=32), got {item!r}")
        from kuka_rl.config import load_yaml

        overrides[key] = load_yaml(text, f"--set {item!r}")
    return overrides


def cmd_train(args: argparse.Namespace) -> int:
    """Train a method from its config file; `--resume` continues the run in --out from its checkpoint."""
    from pathlib import Path

    from kuka_rl.config import load_config
    from kuka_rl.training import train
    from kuka_rl.training.learner import checkpoint_config

    resume_overrides = None
    if args.resume:
        if not args.out and not args.config:
            raise ValueError("--resume needs --out, the run directory to continue (or --config for runs/<method>)")
        out = Path(args.out) if args.out else Path("runs") / load_config(args.config).learner.method
        if not (out / "checkpoint").exists():
            raise ValueError(f"--resume: no checkpoint in {str(out)!r}")
        resume_overrides = _config_overrides(args)
        config = checkpoint_config(out, resume_overrides)  # fails here on a key a resume cannot change
        print(f"resuming {out}: the run's saved config is used (not --config's), with the --set keys a resume "
              "may change (learning rates, exploration noise, batch, update ratio, cadence); --episodes counts "
              "episodes to add", file=sys.stderr)
    else:
        if not args.config:
            raise ValueError("--config is required (or --resume --out DIR to continue a run)")
        config = load_config(args.config, _config_overrides(args))  # fails here, before any training
        out = Path(args.out) if args.out else Path("runs") / config.learner.method
        if (out / "checkpoint").exists():  # a progress.csv alone is a run that crashed before its first checkpoint
            raise ValueError(f"{str(out)!r} already holds a run; pass --resume to continue it or choose another --out")
    with stop_on_signals() as stop:  # the trainer checkpoints after the episode in progress and stops
        result = train(config, out, episodes=args.episodes, resume=args.resume, stop=stop,
                       resume_overrides=resume_overrides)
    print(f"{config.learner.method}: {result.episodes} episodes, {result.env_steps} env steps, "
          f"{result.updates} updates; success {result.success_rate:.3f} this session; run in {result.out}")
    return 0


def cmd_experiment(args: argparse.Namespace) -> int:
    """Run every (method, seed) pair of an experiment file (parallel, resumable), then aggregate; 1 if any failed."""
    from kuka_rl.experiment import report_experiment, run_experiment

    if args.report:
        report_experiment(args.file, out=args.out)
        return 0
    _, failed = run_experiment(args.file, out=args.out, parallel=args.parallel)
    if failed:
        print(f"kuka_rl experiment: {failed} run(s) failed or not archived; see the lines above", file=sys.stderr)
    return 1 if failed else 0


def _policy_path(checkpoint: str) -> str:
    """A --checkpoint argument: 'shipped' names the packaged policy."""
    from kuka_rl.checkpoint import SHIPPED_POLICY

    return str(SHIPPED_POLICY) if checkpoint == "shipped" else checkpoint


def _check_output_file(option: str, path: str | Path) -> None:
    """An output FILE, checked before any episode runs: it is written only after all of them."""
    import os

    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{option} {str(target)!r} is a directory; give a file path")
    folder = nearest_existing(target.parent)  # missing folders are made at the write
    if not folder.is_dir():
        raise ValueError(f"{option} {str(target)!r}: {str(folder)!r} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {str(target)!r}: folder {str(folder)!r} is not writable")


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Greedy evaluation of a checkpoint: success rate, Wilson 95 % interval, per-object success."""
    from kuka_rl.training import evaluate
    from kuka_rl.training.evaluate import write_eval_record

    if args.json:
        _check_output_file("--json", args.json)
    checkpoint = _policy_path(args.checkpoint)
    recorder = _video_recorder(args)  # checked before any episode runs
    result = evaluate(checkpoint, split=args.split, episodes=args.episodes, seed=args.seed, recorder=recorder,
                      workers=args.workers)
    print(result.report())
    if args.json:
        write_eval_record(args.json, checkpoint, args.split, args.seed, result)
        print(f"wrote {args.json}")
    _save_video(recorder)
    return 0


def _exported_source(run: str | Path) -> Path:
    """What exporting ``run`` ships: a run directory's selected snapshot (`kuka_rl select` or the experiment
    runner's selection wrote it, and its eval_*.json evaluated it) if it has one, else the path itself."""
    from kuka_rl.training.selection import SELECTED_POLICY

    selected = Path(run) / f"{SELECTED_POLICY}.json"
    return selected if Path(run).is_dir() and selected.is_file() else Path(run)


def _trained_episodes(checkpoint: str | Path) -> int:
    from kuka_rl.checkpoint import SIDECAR, is_policy_file, resolve_checkpoint_dir

    source = _exported_source(checkpoint)
    sidecar = source if is_policy_file(source) else resolve_checkpoint_dir(source) / SIDECAR
    try:
        return int(json.loads(sidecar.read_text())["counters"]["episode"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{str(sidecar)!r}: cannot read the checkpoint's episode count ({error})") from None


def _read_eval_record(path: str | Path, trained: int) -> dict:
    """An `evaluate --json` record, refused unless it evaluated the checkpoint with ``trained`` episodes."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{str(path)!r}: cannot read an evaluation record ({error})") from None
    if not isinstance(record, dict) or "split" not in record or "success_rate" not in record:
        raise ValueError(f"{str(path)!r}: not a `kuka_rl evaluate --json` record")
    if record.get("trained_episodes") != trained:
        raise ValueError(f"{str(path)!r} evaluated a checkpoint of {record.get('trained_episodes')} episodes, "
                         f"this one has {trained}; evaluate it again")
    return record


def _select_checkpoint(checkpoints: list[str], split: str | None) -> str:
    """One checkpoint, or the run whose ``eval_<split>.json`` has the highest success rate (ties: the first)."""
    if len(checkpoints) == 1:
        return checkpoints[0]
    if not split:
        raise ValueError("several --checkpoint runs need --select-by SPLIT (their eval_<SPLIT>.json decides)")
    rates = [(_read_eval_record(Path(c) / f"eval_{split}.json", _trained_episodes(c))["success_rate"], -i, c)
             for i, c in enumerate(checkpoints)]
    best = max(rates)
    for rate, _, c in rates:
        print(f"{c}: success {rate:.3f} on {split}" + ("  <- exported" if c == best[2] else ""))
    return best[2]


def _run_evaluations(run: Path, trained: int) -> list[dict]:
    """The run directory's own eval_*.json of this checkpoint; older ones are left out, with a note."""
    records = []
    for path in sorted(run.glob("eval_*.json")):
        try:
            records.append(_read_eval_record(path, trained))
        except ValueError as error:
            print(f"not kept in the sidecar: {error}", file=sys.stderr)
    return records


def _evaluations_by_name(records: list[dict]) -> dict[str, dict]:
    """The sidecar's evaluations: the split's name for evaluation seed 0 (what docs quote), ``<split>_seed<N>`` for
    another seed, so an evaluation on other scenes sits beside the first instead of replacing it."""
    named: dict[str, dict] = {}
    for record in records:
        seed = record.get("seed", 0)
        name = record["split"] if seed == 0 else f"{record['split']}_seed{seed}"
        if name in named:
            raise ValueError(f"two evaluations of split {record['split']!r} with evaluation seed {seed}; keep one")
        named[name] = record
    return named


def cmd_select(args: argparse.Namespace) -> int:
    """The best snapshot of the runs on validation scenes (training objects or --split, training physics) as a
    policy file."""
    from kuka_rl.training.selection import check_selection, policy_stem, score_during, select_policy

    check_selection(args.episodes, args.last, args.finalists, args.final_episodes, args.workers, args.split)
    _check_distinct_runs(args.runs)
    _check_select_outputs(args.runs, args.out)
    known = None
    if args.during is not None:
        command = _during_command(args.during)
        code, known = score_during(command, [Path(run) for run in args.runs], args.split, args.episodes, args.seed)
        if code != 0:
            how = f"exited with {code}" if code > 0 else f"was stopped by {signal.Signals(-code).name}"
            print(f"kuka_rl select: the training command {how}; nothing selected", file=sys.stderr)
            return code if code > 0 else 1
    for run in args.runs:
        if not Path(run).is_dir():
            raise ValueError(f"{run!r} is not a run directory")
    best, pool = select_policy(args.runs, episodes=args.episodes, seed=args.seed, split=args.split, out=args.out,
                               last=args.last, finalists=args.finalists, final_episodes=args.final_episodes,
                               workers=args.workers, known=known)
    out = policy_stem(args.runs, args.out)
    finalists = sum(1 for c in pool if c.final_episodes)
    final = f" + {best.final_successes}/{best.final_episodes} in the final round of {finalists}" if finalists else ""
    print(f"selected {best.path} (episode {best.episode}): {best.successes}/{best.episodes} validation "
          f"successes{final}, best of {len(pool)} candidates; wrote {out.with_suffix('.json')}\n"
          f"its evaluation: kuka_rl evaluate --checkpoint {out.with_suffix('.json')} --split default")
    return 0


def _check_distinct_runs(runs: list[str]) -> None:
    """The same folder named twice (``RUN RUN/``) would be scored or archived twice."""
    seen: dict[Path, str] = {}
    for run in runs:
        key = Path(run).resolve()
        if key in seen:
            raise ValueError(f"{run!r} names the same folder as {seen[key]!r}; name each run once")
        seen[key] = run


def _check_select_outputs(runs: list[str], out: str | None) -> None:
    """Every file select writes, checked before the scoring (and --during's training) that comes first."""
    from kuka_rl.training.selection import selection_outputs

    targets = selection_outputs(runs, out)
    for target in targets:
        _check_output_file("--out", target)
    _check_folder_makable("--out", targets[0])


def _check_folder_makable(option: str, target: Path) -> None:
    """A folder can be made where ``target`` goes: os.access says yes to root even where mkdir fails (/proc),
    so one is made in the nearest existing folder and removed."""
    import os
    import tempfile

    folder = nearest_existing(target.parent)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".kuka_rl-check-", dir=folder))
    except OSError as error:
        raise ValueError(f"{option} {str(target)!r}: cannot write in {str(folder)!r} "
                         f"({error.strerror or error})") from None


def _during_command(text: str) -> list[str]:
    """``--during``'s command line as arguments, checked before it starts."""
    try:
        command = shlex.split(text)
    except ValueError as error:
        raise ValueError(f"--during {text!r}: {error}") from None
    if not command:
        raise ValueError("--during needs a command, e.g. 'kuka_rl launch config/recipe.yaml --out RUN'")
    if shutil.which(command[0]) is None:
        raise ValueError(f"--during: {command[0]!r} is not a program on PATH")
    return command


def cmd_export(args: argparse.Namespace) -> int:
    """A checkpoint's policy alone (actor or Q network) as <out>.safetensors + <out>.json, e.g. for shipping.

    A run directory with a selected snapshot exports that snapshot: it is what the run's evaluations measured."""
    from kuka_rl.checkpoint import export_policy, is_policy_file, load_policy, write_policy

    chosen = _select_checkpoint([_policy_path(c) for c in args.checkpoint], args.select_by)
    trained = _trained_episodes(chosen)
    if args.eval_json:
        records = [_read_eval_record(p, trained) for p in args.eval_json]
    else:
        records = _run_evaluations(Path(chosen), trained) if Path(chosen).is_dir() else []
    extra: dict = {"evaluations": _evaluations_by_name(records)} if records else {}
    if args.note:
        extra["note"] = args.note
    source = _exported_source(chosen)
    if is_policy_file(source):
        meta, agent = load_policy(source)
        sidecar = write_policy(args.out, agent, config=meta["config"], counters=meta["counters"],
                               agent_hparams=meta["agent_hparams"], ger=meta.get("ger"), source=str(source),
                               extra={**meta.get("extra", {}), **extra})
    else:
        sidecar = export_policy(chosen, args.out, extra=extra)
    weights = sidecar.with_suffix(".safetensors")
    print(f"exported {weights} ({weights.stat().st_size / 1e3:.0f} kB) and {sidecar}")
    return 0


def cmd_burn_in(args: argparse.Namespace) -> int:
    """Collect transitions with a trained agent (or the scripted controller) into a burn-in file (report 4.4)."""
    from kuka_rl.config import load_config
    from kuka_rl.training import collect_burn_in, collect_scripted_burn_in

    if bool(args.checkpoint) == bool(args.scripted):
        raise ValueError("burn-in needs exactly one source: --checkpoint RUN or --scripted --config FILE")
    _check_output_file("--out", args.out)
    if args.scripted:
        if not args.config:
            raise ValueError("--scripted needs --config, the method file whose env the transitions are for")
        if args.explore:
            raise ValueError("--explore adds a trained agent's exploration noise; the scripted controller has "
                             "none (use --checkpoint, or drop --explore)")
        overrides = {"sim_node.physics": args.physics} if args.physics else None
        summary = collect_scripted_burn_in(load_config(args.config, overrides), args.transitions, args.out,
                                           seed=args.seed, workers=args.workers)
    else:
        if args.workers != 1:
            raise ValueError("--workers splits a --scripted burn-in; an agent's runs in one process")
        summary = collect_burn_in(_policy_path(args.checkpoint), args.transitions, args.out, explore=args.explore,
                                  seed=args.seed, physics=args.physics)
    print(f"burn-in: {summary['transitions']} transitions from {summary['episodes']} episodes "
          f"({summary['successes']} successes) saved to {args.out}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """Report figures from run directories' progress.csv."""
    from kuka_rl.plots import FIGURES, plot_runs

    figures = [f.strip() for f in args.figures.split(",") if f.strip()]
    if not figures:
        raise ValueError(f"--figures {args.figures!r} names no figure; choose from {', '.join(FIGURES)}")
    for path in plot_runs(args.runs, args.out, window=args.window, group=args.group, figures=figures,
                          prefix=args.prefix):
        print(path)
    return 0


def cmd_archive(args: argparse.Namespace) -> int:
    """Finished runs' learning curves and evaluation records, small enough to commit (kuka_rl.curves)."""
    from kuka_rl.curves import archive_runs

    if not args.out:
        raise ValueError("--out '' names no folder; give the archive folder")
    _check_distinct_runs(args.runs)
    for run in args.runs:
        if not Path(run).is_dir():
            raise ValueError(f"{run!r} is not a run directory")
    for path in archive_runs(args.runs, args.out):
        print(f"{path} ({path.stat().st_size} bytes)")
    return 0


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text}")
    return value


def _ros_tool(args: argparse.Namespace, run) -> int:
    """Runs a topic/node tool; its user-facing failures (unknown topic, no message in time) exit 1."""
    from kuka_rl.devtools.topic_tools import ToolError

    try:
        return run()
    except ToolError as error:
        name = " ".join(p for p in (args.command, getattr(args, "subcommand", None)) if p)
        print(f"kuka_rl {name}: error: {error}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `kuka_rl topic echo ... | head`: the reader left, which is fine
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def cmd_topic(args: argparse.Namespace) -> int:
    """`kuka_rl topic list|echo|hz|info`: ros2 topic on rclpy's graph API."""
    from kuka_rl.devtools import topic_tools

    if args.subcommand == "list":
        return _ros_tool(args, lambda: topic_tools.topic_list(args.show_types, args.include_hidden, args.wait))
    if args.subcommand == "echo":
        truncate = None if args.full_length else args.truncate_length
        return _ros_tool(args, lambda: topic_tools.topic_echo(args.topic, args.type, args.once, args.timeout,
                                                              truncate, args.no_arr, args.wait))
    if args.subcommand == "hz":
        return _ros_tool(args, lambda: topic_tools.topic_hz(args.topic, args.window, args.duration, args.wait))
    return _ros_tool(args, lambda: topic_tools.topic_info(args.topic, args.verbose, args.wait))


def cmd_node(args: argparse.Namespace) -> int:
    """`kuka_rl node list`."""
    from kuka_rl.devtools import topic_tools

    return _ros_tool(args, lambda: topic_tools.node_list(args.include_hidden, args.wait))


def cmd_run(args: argparse.Namespace) -> int:
    """`kuka_rl run <node> [--ros-args ...]`, as `ros2 run kuka_rl <node>` would."""
    from kuka_rl.devtools.launch import run_node

    return run_node(args.node, args.args)


def cmd_launch(args: argparse.Namespace) -> int:
    """`kuka_rl launch config/<method>.yaml`: the learner and N sim/actor pairs as supervised processes."""
    from kuka_rl.devtools.launch import launch_graph

    return launch_graph(args.config, actors=args.actors, episodes=args.episodes, dry_run=args.dry_run,
                        sigint_timeout=args.sigint_timeout, run_dir=args.out, record=args.record,
                        discovery=args.discovery, run_key=args.run_key, resume=args.resume)


def cmd_bag(args: argparse.Namespace) -> int:
    """`kuka_rl bag record|info|play`: rosbag2-style bags (metadata.yaml + MCAP) on rclpy."""
    from kuka_rl.devtools import bag

    if args.subcommand == "record":
        out = args.output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        bag.record(out, args.topics, all_topics=args.all, include_hidden=args.include_hidden,
                   compression=args.compression)
    elif args.subcommand == "info":
        print(bag.format_info(bag.bag_info(args.bag)))
    else:
        bag.play(args.bag, args.topics, rate=args.rate, wait_s=args.wait)
    return 0


def _speed_factor(text: str) -> float:
    from kuka_rl.devtools.bag import BagError, check_rate

    try:
        return check_rate(float(text))
    except BagError as error:  # (a ValueError: first)
        raise argparse.ArgumentTypeError(str(error).removeprefix("--rate ")) from None
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite speed factor, got {text!r}") from None


def _add_bag_parser(sub) -> None:
    bag = sub.add_parser("bag", help="record, inspect and play rosbag2-style bags (metadata.yaml + MCAP)")
    bsub = bag.add_subparsers(dest="subcommand", required=True)
    rec = bsub.add_parser("record", help="record topics into a bag folder until Ctrl-C (like ros2 bag record)")
    rec.add_argument("topics", nargs="*", metavar="TOPIC",
                     help="topics to record; TOPIC:TYPE (e.g. /episodes:std_msgs/msg/Float32MultiArray) "
                          "subscribes at once, before the topic is on the graph")
    rec.add_argument("-a", "--all", action="store_true", help="record every topic on the graph")
    rec.add_argument("--include-hidden", action="store_true", help="with --all: hidden topics too")
    rec.add_argument("-o", "--output", default=None, metavar="DIR",
                     help="bag folder, must not exist or be empty (default rosbag2_<date>-<time>)")
    rec.add_argument("--compression", default="zstd", choices=["zstd", "lz4", "none"],
                     help="MCAP chunk compression (default %(default)s)")
    info = bsub.add_parser("info", help="a bag's topics, types, message counts and duration")
    info.add_argument("bag", metavar="DIR", help="bag folder")
    play = bsub.add_parser("play", help="publish a bag's messages again, with their recorded timing")
    play.add_argument("bag", metavar="DIR", help="bag folder")
    play.add_argument("--topics", nargs="+", default=None, metavar="TOPIC", help="play only these topics")
    play.add_argument("--rate", type=_speed_factor, default=1.0,
                      help="speed factor, finite and >= 0.001 (default %(default)s)")
    play.add_argument("--wait", type=_positive_float, default=10.0,
                      help="seconds to wait for a subscriber on every played topic (default %(default)s)")
    bag.set_defaults(func=cmd_bag)


def cmd_check_driver(args: argparse.Namespace) -> int:
    """`kuka_rl check-driver --ns /arm0`: the driver contract's rules, PASS/FAIL, against a live driver."""
    from kuka_rl.devtools.check_driver import check_driver

    objects = "default"
    if args.config is not None:
        from kuka_rl.config import load_config

        objects = load_config(args.config).sim.objects
    return _ros_tool(args, lambda: check_driver(args.ns, args.timeout, objects))


def _add_ros_parsers(sub) -> None:
    from kuka_rl.devtools.launch import NODES  # no rclpy: the launcher only manages processes
    from kuka_rl.devtools.topic_tools import DEFAULT_TRUNCATE, DEFAULT_WAIT_S, LIST_WAIT_S

    wait_help = "seconds to wait for discovery (default %(default)s)"
    topic = sub.add_parser("topic", help="inspect topics on the ROS 2 graph (like ros2 topic)")
    tsub = topic.add_subparsers(dest="subcommand", required=True)
    tl = tsub.add_parser("list", help="topic names on the graph")
    tl.add_argument("-t", "--show-types", action="store_true", help="also print each topic's type")
    tl.add_argument("-a", "--include-hidden", action="store_true", help="also list hidden topics")
    tl.add_argument("--wait", type=_positive_float, default=LIST_WAIT_S, help=wait_help)
    te = tsub.add_parser("echo", help="print the messages on a topic, field by field")
    te.add_argument("topic", help="topic name, e.g. /arm0/joint_states")
    te.add_argument("type", nargs="?", default=None, help="message type (default: from the graph)")
    te.add_argument("--once", action="store_true", help="print one message and exit")
    te.add_argument("--timeout", type=_positive_float, default=None,
                    help="exit (code 1 if none came) after this many seconds without a message")
    te.add_argument("--truncate-length", type=_positive_int, default=DEFAULT_TRUNCATE,
                    help="cut strings and sequences longer than this (default %(default)s)")
    te.add_argument("--full-length", action="store_true", help="print sequences and strings in full")
    te.add_argument("--no-arr", action="store_true", help="print sequences as their type and length only")
    te.add_argument("--wait", type=_positive_float, default=DEFAULT_WAIT_S, help=wait_help)
    th = tsub.add_parser("hz", help="the rate a topic is published at")
    th.add_argument("topic")
    th.add_argument("--window", type=_positive_int, default=10_000, help="periods averaged (default %(default)s)")
    th.add_argument("--duration", type=_positive_float, default=None,
                    help="measure this many seconds from the first message, print the final figures, exit")
    th.add_argument("--wait", type=_positive_float, default=DEFAULT_WAIT_S, help=wait_help)
    ti = tsub.add_parser("info", help="a topic's type, publishers and subscriptions")
    ti.add_argument("topic")
    ti.add_argument("-v", "--verbose", action="store_true", help="each endpoint's node and QoS")
    ti.add_argument("--wait", type=_positive_float, default=DEFAULT_WAIT_S, help=wait_help)
    topic.set_defaults(func=cmd_topic)

    node = sub.add_parser("node", help="inspect nodes on the ROS 2 graph (like ros2 node)")
    nsub = node.add_subparsers(dest="subcommand", required=True)
    nl = nsub.add_parser("list", help="fully qualified node names")
    nl.add_argument("-a", "--include-hidden", action="store_true", help="also list hidden nodes")
    nl.add_argument("--wait", type=_positive_float, default=LIST_WAIT_S, help=wait_help)
    node.set_defaults(func=cmd_node)

    run = sub.add_parser("run", help="run one node, like `ros2 run kuka_rl <node> [--ros-args ...]`")
    run.add_argument("node", choices=list(NODES), help=" | ".join(NODES))
    run.add_argument("args", nargs=argparse.REMAINDER, help="passed to the node, e.g. --ros-args -p key:=value")
    run.set_defaults(func=cmd_run)

    la = sub.add_parser("launch", help="the training graph: learner_node + N sim_node/actor_node pairs")
    la.add_argument("config", help="YAML params file, e.g. config/ddpg_per_ger.yaml")
    la.add_argument("--actors", type=_positive_int, default=1, help="sim/actor pairs, in /arm0, /arm1, ...")
    la.add_argument("--episodes", type=_positive_int, default=None, help="overrides learner_node.episodes")
    la.add_argument("--sigint-timeout", type=_positive_float, default=10.0,
                    help="on Ctrl-C, seconds the nodes get to exit before SIGTERM (default %(default)s)")
    la.add_argument("--out", default=None,
                    help="the learner's run directory (checkpoint, progress.csv, summary.json; default runs/learner)")
    la.add_argument("--resume", action="store_true",
                    help="continue the run in --out from its checkpoint (without it, an --out holding a run "
                         "is refused)")
    la.add_argument("--record", action="store_true",
                    help="also record /episodes, /learner/metrics and the arm topics into <out>/bag (kuka_rl bag)")
    la.add_argument("--discovery", choices=["localhost", "subnet"], default="localhost",
                    help="localhost (default): the graph is private to this host, on ROS_DOMAIN_ID (or a picked "
                         "domain, never 0); subnet: other hosts can join it, on purpose")
    la.add_argument("--run-key", default=None, metavar="FILE",
                    help="authenticate /episodes and /policy_weights with the key in FILE (mode 0600; made if "
                         "missing): for graphs that span hosts")
    la.add_argument("--dry-run", action="store_true", help="print the processes it would start, start none")
    la.set_defaults(func=cmd_launch)

    cd = sub.add_parser("check-driver", help="probe a live arm driver against the driver contract (exit 1: a MUST "
                        "failed; docs/real-robot.md)")
    cd.add_argument("--ns", required=True, help="the driver's namespace, e.g. /arm0 (no actor_node running there)")
    cd.add_argument("--timeout", type=_positive_float, default=10.0,
                    help="seconds to wait for the driver, each reset and each answer (default %(default)s)")
    cd.add_argument("--config", default=None,
                    help="the run's params file: its sim_node.objects is the object set (default: 'default')")
    cd.set_defaults(func=cmd_check_driver)


class _StoreOnce(argparse._StoreAction):
    """``store``, except that an option given twice is an error: argparse keeps the last value silently, so
    ``--config a.yaml --config b.yaml`` would train on b alone (layer files with --set instead)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        seen = namespace.__dict__.setdefault("_given_once", set())
        if option_string is not None and self.dest in seen:
            hint = " (override single keys with --set)" if self.dest == "config" else ""
            parser.error(f"{'/'.join(self.option_strings)} given twice; give it once{hint}")
        seen.add(self.dest)
        super().__call__(parser, namespace, values, option_string)


class _Parser(argparse.ArgumentParser):
    """Every subcommand's parser (subparsers take their parent's class) stores single options once."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="kuka_rl", description="Kuka grasping: train, evaluate, run nodes.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="scripted vs random grasping in KukaGraspEnv")
    demo.add_argument("--episodes", type=_positive_int, default=30)
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--objects", default="default", help=" | ".join(OBJECT_SETS))
    demo.add_argument("--num-objects", type=_positive_int, default=1)
    demo.add_argument("--footprint", action="store_true",
                      help="the scripted policy also sees the object's footprint: it turns the gripper square to "
                      "the footprint's long side (the recipe's burn-in source)")
    _add_video_arguments(demo, "the scripted policy's first episodes")
    demo.set_defaults(func=cmd_demo)

    tr = sub.add_parser("train", help="train a method from config/<method>.yaml")
    tr.add_argument("--config", help="YAML params file, e.g. config/ddpg_per_ger.yaml (not needed with --resume)")
    tr.add_argument("--episodes", type=_positive_int, default=None,
                    help="episodes to run now (default: up to learner_node.episodes in total)")
    tr.add_argument("--seed", type=int, default=None, help="overrides learner_node.seed")
    tr.add_argument("--out", default=None, help="run directory (default runs/<method>)")
    tr.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    tr.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a config key, e.g. learner_node.batch_size=32 (repeatable); with --resume only "
                    "the keys of a fine-tune: learning rates, noise_sigma, actor_smoothing, batch_size, "
                    "updates_per_step, cadence, a larger buffer_capacity")
    tr.set_defaults(func=cmd_train)

    ex = sub.add_parser("experiment", help="train (method, seed) pairs from an experiment file, then aggregate")
    ex.add_argument("file", help="experiment YAML, e.g. config/experiments/report_smoke.yaml")
    ex.add_argument("--out", default=None, help="output folder (default runs/experiments/<name>)")
    ex.add_argument("--report", action="store_true",
                    help="run nothing: show each run's progress and write results.json/md from what is done")
    ex.add_argument("--parallel", type=_positive_int, default=None,
                    help="runs at once (default: the file's parallel, else the core count)")
    ex.set_defaults(func=cmd_experiment)

    ev = sub.add_parser("evaluate", help="evaluate a checkpoint without exploration")
    ev.add_argument("--checkpoint", required=True,
                    help="checkpoint or run directory, an exported policy's .json, or 'shipped' (the packaged policy)")
    ev.add_argument("--split", default="test", choices=list(OBJECT_SETS))
    ev.add_argument("--episodes", type=_positive_int, default=100)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--json", default=None, metavar="FILE", help="also write the result as JSON to FILE")
    ev.add_argument("--workers", type=_positive_int, default=1,
                    help="processes that play the episodes (the same result with any number)")
    _add_video_arguments(ev, "the first episodes")
    ev.set_defaults(func=cmd_evaluate)

    se = sub.add_parser("select", help="pick the best policy snapshot of a run (or of several) on validation scenes")
    se.add_argument("runs", nargs="+", metavar="RUN", help="run directories (learner_node.snapshot_every > 0)")
    se.add_argument("--episodes", type=_positive_int, default=100, help="validation episodes per candidate")
    se.add_argument("--seed", type=int, default=0)
    se.add_argument("--last", type=_positive_int, default=None, help="only each run's last N candidates")
    se.add_argument("--finalists", type=_positive_int, default=0,
                    help="the best N of the first round play --final-episodes fresh validation scenes more; the "
                         "most successes over both rounds wins (a smaller winner's curse)")
    se.add_argument("--final-episodes", type=_positive_int, default=0, help="validation episodes per finalist")
    se.add_argument("--workers", type=_positive_int, default=1, help="candidates scored at once (processes)")
    se.add_argument("--split", default=None, choices=list(VALIDATION_SPLITS),
                    help="validation objects (default: each run's training objects; never the held-out ones)")
    se.add_argument("--out", default=None, help="policy path without suffix (default: <first RUN>/selected_policy)")
    se.add_argument("--during", default=None, metavar="COMMAND",
                    help="run COMMAND (the training that writes RUN, e.g. 'kuka_rl launch ... --out RUN') and "
                         "score each snapshot as it appears, at the lowest CPU priority, while it runs; then "
                         "select as without it (the same result, sooner)")
    se.set_defaults(func=cmd_select)

    xp = sub.add_parser("export", help="write a checkpoint's policy alone (small safetensors + JSON sidecar)")
    xp.add_argument("--checkpoint", required=True, action="append",
                    help="checkpoint, run directory, exported policy or 'shipped'; repeat with --select-by to export "
                    "the best of several runs")
    xp.add_argument("--select-by", default=None, choices=list(OBJECT_SETS),
                    help="pick the run whose eval_<SPLIT>.json (kuka_rl experiment) has the highest success")
    xp.add_argument("--out", required=True, help="output path without suffix, e.g. kuka_rl/assets/shipped_policy")
    xp.add_argument("--eval-json", action="append", metavar="FILE",
                    help="an `evaluate --json` record to keep in the sidecar (repeatable; default: the run "
                         "directory's eval_*.json)")
    xp.add_argument("--note", default="", help="free text kept in the sidecar (how the policy was made)")
    xp.set_defaults(func=cmd_export)

    bi = sub.add_parser("burn-in", help="collect a trained agent's transitions into a burn-in file")
    bi.add_argument("--checkpoint", default=None,
                    help="the trained agent whose transitions are collected (a run, a policy .json or 'shipped')")
    bi.add_argument("--scripted", action="store_true",
                    help="collect from the scripted controller instead (needs --config)")
    bi.add_argument("--config", default=None, help="with --scripted: method file the env is built from")
    bi.add_argument("--transitions", type=_positive_int, default=10_000)
    bi.add_argument("--out", required=True, help="output file (.safetensors)")
    bi.add_argument("--explore", action="store_true",
                    help="with --checkpoint: act with exploration noise (the scripted controller has none)")
    bi.add_argument("--physics", choices=PHYSICS_NAMES, default=None,
                    help="the physics profile to collect in (default: the agent's own, or --config's with "
                         "--scripted)")
    bi.add_argument("--seed", type=int, default=0)
    bi.add_argument("--workers", type=_positive_int, default=1,
                    help="with --scripted: processes that collect it (the same file with any number)")
    bi.set_defaults(func=cmd_burn_in)

    pl = sub.add_parser("plot", help="report figures from run directories")
    pl.add_argument("runs", nargs="+", help="run directories holding progress.csv, or their archives "
                                            "(kuka_rl archive)")
    pl.add_argument("--out", default="plots", help="output directory for PNG files")
    pl.add_argument("--window", type=_positive_int, default=100, help="moving-average window in episodes")
    pl.add_argument("--group", action="store_true",
                    help="one line per parent folder (an experiment's <method>/seed<S>): seed mean, min-max band")
    pl.add_argument("--figures", default="curves,objects,rewards,success",
                    help="comma-separated subset of curves, objects, rewards, success (training success against "
                         "episodes and wall-clock) (default: all)")
    pl.add_argument("--prefix", default="", help="prepended to every PNG file name")
    pl.set_defaults(func=cmd_plot)

    ar = sub.add_parser("archive", help="keep finished runs' learning curves and evaluations, small enough to commit")
    ar.add_argument("runs", nargs="+", metavar="RUN", help="run directories (<method>/<seed folder>)")
    ar.add_argument("--out", required=True,
                    help="archive folder: each RUN goes to OUT/<method>/<seed folder>, which kuka_rl plot reads")
    ar.set_defaults(func=cmd_archive)

    _add_ros_parsers(sub)
    _add_bag_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as error:
        parser.exit(2, f"kuka_rl {args.command}: error: {error}\n")
    except OSError as error:  # an output path that cannot be written (a file in the way, no permission, disk full)
        where = f" ({error.filename})" if error.filename else ""
        parser.exit(2, f"kuka_rl {args.command}: error: {error.strerror or error}{where}\n")
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
