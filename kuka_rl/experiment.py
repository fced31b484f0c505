"""Experiment runner: a set of (method, seed) training runs with a shared episode budget, then a results table.

Experiment file (``config/experiments/<name>.yaml``)::

    name: report_smoke            # label; default output folder runs/experiments/<name>
    methods: [ddqn, ddpg, ...]    # each one config/<method>.yaml (kuka_rl.config.METHODS)
    seeds: [0, 1, 2]              # every method runs once per seed
    episodes: 200                 # shared budget: episodes per run
    overrides: {learner_node.batch_size: 32}   # optional: dotted config keys applied to every run
    method_overrides:             # optional: dotted config keys for one method's runs only (win over overrides)
      ddpg_per_ger: {learner_node.burn_in_file: runs/burn_in.safetensors}
    order: seed                   # optional: 'method' (default: every seed of a method, then the next method)
                                  # or 'seed' (every method's first seed first: a partial study covers all methods)
    parallel: 2                   # optional: runs at once (default os.cpu_count())
    eval_episodes: 50             # optional: noise-free evaluation episodes per split after training (default 0)
    eval_splits: [default, test]  # optional: object sets to evaluate on (default: training objects, held-out)
    select_episodes: 100          # optional: evaluate the run's best snapshot, chosen by `kuka_rl select` on this
                                  # many validation episodes (needs learner_node.snapshot_every), not its last
    select_split: train           # optional: validate on these objects (`kuka_rl select --split`; default the
                                  # run's training objects; never the held-out ones)
    select_last: 30               # optional: only the run's last N candidates (`kuka_rl select --last`): a long
                                  # run chooses among as many snapshots as a short one
    reference: {ddpg: "65-70 %"}  # optional: the report's figure per method, a column of the table
    archive: docs/results/curves/x  # optional: each finished run's curves and evaluations (kuka_rl.curves) go to
                                  # <archive>/<method>/seed<S>/ as soon as it is done: small enough to commit

Each pair runs as its own ``python -m kuka_rl.cli train`` process into ``<out>/<method>/seed<S>/``, its
stdout/stderr going to ``<out>/<method>/seed<S>.log``, supervised as ``kuka_rl launch`` supervises its nodes
(kuka_rl.devtools.supervise: own process groups, no orphans; Ctrl-C stops every run). Resumable: a run whose
checkpoint holds the budget is skipped, one with fewer episodes is continued with ``--resume``, any other
starts fresh. With ``archive``, a run without a folder whose archive records the whole budget and every
evaluation counts as finished (it ran on a machine that is gone; its committed record stands in the tables).
Wall-clock seconds spent in a run's training processes (summed over its sessions, interrupted ones included) are kept in
``<run dir>/wallclock.json``. With ``eval_episodes``, each finished run's checkpoint is then evaluated without
exploration (``kuka_rl evaluate --json``, evaluation seed 0: every run sees the same scenes) into
``<run dir>/eval_<split>.json``; an evaluation is redone only when it is missing or its checkpoint changed.
With ``select_episodes``, ``kuka_rl select`` first picks the run's best snapshot on validation scenes of its
own (kuka_rl.training.selection) and the evaluations are of ``<run dir>/selected_policy.json``.

Aggregates, per method over seeds: final training success (the last 100 episodes' success rate; mean and
sample sd over seeds), cumulative reward (sum of ``reward`` over the budget; mean over seeds), episodes to
reach 50 % and 90 % running success (first episode whose trailing full 100-episode window reaches the
threshold; mean over the seeds that reached it, 'never' if none did), wall-clock per run (mean), and per
evaluation split the success rate (mean +/- sd over seeds) with the Wilson 95 % interval of the pooled episodes.
Written to ``<out>/results.json`` and ``<out>/results.md``.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kuka_rl.config import METHODS, load_config, load_yaml, method_config_path, read_text_file
from kuka_rl.curves import archive_run, read_progress_rows
from kuka_rl.devtools.supervise import ChildExit, Launcher, ProcessSpec
from kuka_rl.envs.objects import OBJECT_SETS
from kuka_rl.training.common import wilson_interval
from kuka_rl.training.selection import SELECTED_POLICY, SELECTION_FILE, VALIDATION_SPLITS

WINDOW = 100  # episodes: the running-success window and the "final success" span
THRESHOLDS = (0.5, 0.9)
KEYS = ("name", "methods", "seeds", "episodes", "overrides", "parallel", "eval_episodes", "eval_splits", "reference",
        "select_episodes", "select_split", "select_last", "method_overrides", "order", "archive")
ORDERS = ("method", "seed")
EXPERIMENT_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")  # a folder name: no path, no dot-folder
DEFAULT_EVAL_SPLITS = ("default", "test")
WALLCLOCK = "wallclock.json"


@dataclass
class Experiment:
    name: str
    methods: list[str]
    seeds: list[int]
    episodes: int
    overrides: dict[str, Any] = field(default_factory=dict)
    parallel: int | None = None  # None: os.cpu_count()
    eval_episodes: int = 0
    eval_splits: list[str] = field(default_factory=lambda: list(DEFAULT_EVAL_SPLITS))
    reference: dict[str, str] = field(default_factory=dict)
    select_episodes: int = 0
    method_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    order: str = "method"
    archive: str | None = None
    select_split: str | None = None  # None: each run's training objects
    select_last: int | None = None  # None: every snapshot is a candidate

    def workers(self) -> int:
        return self.parallel or os.cpu_count() or 1


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def parse_experiment(data: Any, source: str = "<experiment>", *, check_overrides: bool = True) -> Experiment:
    """Validates an experiment mapping; ``ValueError`` naming the offending key."""
    if not isinstance(data, dict):
        raise ValueError(f"{source}: an experiment file must be a mapping with keys {', '.join(KEYS)}")
    unknown = sorted(str(k) for k in data if k not in KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {', '.join(map(repr, unknown))}; valid: {', '.join(KEYS)}")
    for key in ("name", "methods", "seeds", "episodes"):
        if key not in data:
            raise ValueError(f"{source}: missing required key {key!r}")
    name = data["name"]
    if not isinstance(name, str) or not EXPERIMENT_NAME.fullmatch(name):
        raise ValueError(f"{source}: 'name' must be letters, digits, '_', '-' or '.' (not first), got {name!r} "
                         "(it names the folder runs/experiments/<name>)")
    methods = data["methods"]
    if not isinstance(methods, list) or not methods:
        raise ValueError(f"{source}: 'methods' must be a non-empty list of method names, got {methods!r}")
    for method in methods:
        if method not in METHODS:
            raise ValueError(f"{source}: 'methods': unknown method {method!r}; valid: {', '.join(METHODS)}")
    if len(set(methods)) != len(methods):
        raise ValueError(f"{source}: 'methods' lists a method twice: {methods!r}")
    seeds = data["seeds"]
    if not isinstance(seeds, list) or not seeds:
        raise ValueError(f"{source}: 'seeds' must be a non-empty list of integers, got {seeds!r}")
    if not all(_is_int(s) for s in seeds):
        raise ValueError(f"{source}: 'seeds' must hold integers only, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{source}: 'seeds' lists a seed twice: {seeds!r}")
    episodes = data["episodes"]
    if not _is_int(episodes) or episodes < 1:
        raise ValueError(f"{source}: 'episodes' must be an integer >= 1, got {episodes!r}")
    overrides = data.get("overrides") or {}
    if not isinstance(overrides, dict) or not all(isinstance(k, str) for k in overrides):
        raise ValueError(f"{source}: 'overrides' must map dotted config keys to values, got {overrides!r}")
    parallel = data.get("parallel")
    if parallel is not None and (not _is_int(parallel) or parallel < 1):
        raise ValueError(f"{source}: 'parallel' must be an integer >= 1, got {parallel!r}")
    eval_episodes = data.get("eval_episodes", 0)
    if not _is_int(eval_episodes) or eval_episodes < 0:
        raise ValueError(f"{source}: 'eval_episodes' must be an integer >= 0, got {eval_episodes!r}")
    splits = data.get("eval_splits", list(DEFAULT_EVAL_SPLITS))
    if (not isinstance(splits, list) or not splits or any(s not in OBJECT_SETS for s in splits)
            or len(set(splits)) != len(splits)):
        raise ValueError(f"{source}: 'eval_splits' must be a non-empty list of distinct object sets from "
                         f"{', '.join(OBJECT_SETS)}, got {splits!r}")
    reference = data.get("reference") or {}
    if not isinstance(reference, dict) or not all(isinstance(v, (str, int, float)) for v in reference.values()):
        raise ValueError(f"{source}: 'reference' must map method names to text, got {reference!r}")
    extra = sorted(str(k) for k in reference if k not in methods)
    if extra:
        raise ValueError(f"{source}: 'reference' names methods not in 'methods': {', '.join(extra)}")
    select_episodes = data.get("select_episodes", 0)
    if not _is_int(select_episodes) or select_episodes < 0:
        raise ValueError(f"{source}: 'select_episodes' must be an integer >= 0, got {select_episodes!r}")
    if select_episodes and not eval_episodes:
        raise ValueError(f"{source}: 'select_episodes' needs 'eval_episodes' (selection picks what is evaluated)")
    select_split = data.get("select_split")
    if select_split is not None and select_split not in VALIDATION_SPLITS:
        raise ValueError(f"{source}: 'select_split' must be one of {', '.join(VALIDATION_SPLITS)}, got "
                         f"{select_split!r} (the held-out objects play no part in selection)")
    if select_split is not None and not select_episodes:
        raise ValueError(f"{source}: 'select_split' needs 'select_episodes'")
    select_last = data.get("select_last")
    if select_last is not None and (not _is_int(select_last) or select_last < 1):
        raise ValueError(f"{source}: 'select_last' must be an integer >= 1, got {select_last!r}")
    if select_last is not None and not select_episodes:
        raise ValueError(f"{source}: 'select_last' needs 'select_episodes'")
    method_overrides = _parse_method_overrides(data.get("method_overrides") or {}, methods, source)
    order = data.get("order", "method")
    if order not in ORDERS:
        raise ValueError(f"{source}: 'order' must be one of {', '.join(ORDERS)}, got {order!r}")
    archive = data.get("archive")
    if archive is not None and (not isinstance(archive, str) or not archive.strip()):
        raise ValueError(f"{source}: 'archive' must be a folder path, got {archive!r}")
    experiment = Experiment(name, list(methods), list(seeds), episodes, dict(overrides), parallel,
                            eval_episodes, list(splits), {k: str(v) for k, v in reference.items()}, select_episodes,
                            method_overrides, order, archive, select_split, select_last)
    if check_overrides:  # fail now, not in every child process (each seed: the seed is a config key too)
        for method, seed in itertools.product(experiment.methods, experiment.seeds):
            try:
                load_config(method_config_path(method), _child_overrides(experiment, method, seed))
            except ValueError as error:
                raise ValueError(f"{source}: 'overrides' with method {method!r}, seed {seed}: {error}") from None
    return experiment


def _parse_method_overrides(data: Any, methods: list[str], source: str) -> dict[str, dict[str, Any]]:
    if not isinstance(data, dict) or not all(isinstance(v, dict) and all(isinstance(k, str) for k in v)
                                             for v in data.values()):
        raise ValueError(f"{source}: 'method_overrides' must map method names to {{dotted key: value}}, got {data!r}")
    extra = sorted(str(k) for k in data if k not in methods)
    if extra:
        raise ValueError(f"{source}: 'method_overrides' names methods not in 'methods': {', '.join(extra)}")
    return {str(k): dict(v) for k, v in data.items()}


def _child_overrides(experiment: Experiment, method: str, seed: int) -> dict[str, Any]:
    return {**experiment.overrides, **experiment.method_overrides.get(method, {}), "learner_node.seed": seed}


def load_experiment(path: str | Path, *, check_overrides: bool = True) -> Experiment:
    path = Path(path)
    text = read_text_file(path, "experiment file")
    data = load_yaml(text, f"experiment file {str(path)!r}")
    return parse_experiment(data, str(path), check_overrides=check_overrides)


# ======================================================================================= planning


@dataclass
class Run:
    method: str
    seed: int
    dir: Path
    action: str = "fresh"  # fresh | resume | skip | error
    done: int = 0  # episodes already in the checkpoint
    note: str = ""
    evals: list[str] = field(default_factory=list)  # splits to evaluate once training is done
    select: bool = False  # pick the best snapshot before the evaluations

    @property
    def log(self) -> Path:
        return self.dir.with_name(self.dir.name + ".log")

    @property
    def label(self) -> str:
        return f"{self.method} seed {self.seed}"


def checkpoint_episodes(run_dir: Path) -> int | None:
    """Episodes in the run's checkpoint; None without one; ValueError if it is unreadable."""
    sidecar = run_dir / "checkpoint" / "checkpoint.json"
    if not (run_dir / "checkpoint").exists():
        return None
    try:
        return int(json.loads(sidecar.read_text())["counters"]["episode"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"checkpoint in {str(run_dir)!r} is unreadable ({error}); move it away to rerun") from None


def archive_dir(experiment: Experiment, method: str, seed: int) -> Path | None:
    return Path(experiment.archive) / method / f"seed{seed}" if experiment.archive else None


def archived_trained(experiment: Experiment, archived: Path) -> int | None:
    """Training episodes of the policy an archive's evaluations are of: the selected snapshot's, else the
    budget (the checkpoint an archived run was evaluated at held it)."""
    if experiment.select_episodes:
        record = _read_selection(archived)
        if experiment.select_split is not None and record.get("split") != experiment.select_split:
            return None  # selected on other objects: not this experiment's evaluation
        try:
            return int(record["selected_episode"])
        except (KeyError, TypeError, ValueError):
            return None
    return experiment.episodes


def archived_run(experiment: Experiment, method: str, seed: int) -> Path | None:
    """The run's archive if it records the whole budget and every evaluation the experiment asks for (a run
    finished on a machine whose run folders are gone); else None."""
    archived = archive_dir(experiment, method, seed)
    if archived is None or not archived.is_dir():
        return None
    try:
        episodes = len(read_progress(archived, experiment.episodes))
    except (OSError, ValueError, EOFError):
        return None
    if episodes < experiment.episodes:
        return None
    trained = archived_trained(experiment, archived) if experiment.eval_episodes else None
    if experiment.eval_episodes and any(read_eval(archived, split, trained, experiment.eval_episodes) is None
                                        for split in experiment.eval_splits):
        return None
    return archived


def _pairs(experiment: Experiment) -> list[tuple[str, int]]:
    if experiment.order == "seed":
        return [(method, seed) for seed in experiment.seeds for method in experiment.methods]
    return [(method, seed) for method in experiment.methods for seed in experiment.seeds]


def plan(experiment: Experiment, out: Path) -> list[Run]:
    runs = []
    for method, seed in _pairs(experiment):
        run = Run(method, seed, out / method / f"seed{seed}")
        try:
            done = checkpoint_episodes(run.dir)
        except ValueError as error:
            run.action, run.note = "error", str(error)
            runs.append(run)
            continue
        if done is None and (archived := archived_run(experiment, run.method, run.seed)) is not None:
            run.action, run.done = "skip", experiment.episodes  # its folder is gone; its record is committed
            run.note = f"finished elsewhere: its curves and evaluations are in {archived}"
            runs.append(run)
            continue
        if done is None or done == 0:
            run.action = "fresh"
        elif done >= experiment.episodes:
            run.action, run.done = "skip", done
            if done > experiment.episodes:
                run.note = f"holds {done} episodes, more than the budget; the first {experiment.episodes} count"
        else:
            run.action, run.done = "resume", done
        if experiment.select_episodes:  # a new checkpoint, another validation size or split: select again
            run.select = run.action != "skip" or selected_episode(run.dir, done, experiment.select_episodes,
                                                                   experiment.select_split,
                                                                   experiment.select_last) is None
        if experiment.eval_episodes:  # training changes the checkpoint: evaluate again; else only what is stale
            trained = None if run.select else evaluated_episodes(experiment, run.dir, done)
            run.evals = [s for s in experiment.eval_splits if run.action != "skip" or run.select
                         or read_eval(run.dir, s, trained, experiment.eval_episodes) is None]
        runs.append(run)
    return runs


def eval_path(run_dir: Path, split: str) -> Path:
    return run_dir / f"eval_{split}.json"


def read_eval(run_dir: Path, split: str, trained: int | None, episodes: int) -> dict[str, Any] | None:
    """The run's evaluation on ``split`` if it is of the current checkpoint with ``episodes`` episodes, else None."""
    try:
        record = json.loads(eval_path(run_dir, split).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("trained_episodes") != trained or record.get("episodes") != episodes:
        return None
    return record


def selected_episode(run_dir: Path, trained: int | None, episodes: int, split: str | None = None,
                     last: int | None = None) -> int | None:
    """The selected policy's training episode, if ``kuka_rl select`` chose it among a checkpoint of ``trained``
    episodes with ``episodes`` validation episodes each (on ``split``'s objects, if given; among the ``last``
    candidates, if given); else None (select again)."""
    record = _read_selection(run_dir)
    try:
        newest = max(int(c["episode"]) for c in record["candidates"])
        chosen = int(record["selected_episode"])
    except (ValueError, KeyError, TypeError):
        return None
    same = (record.get("episodes") == episodes and (split is None or record.get("split") == split)
            and record.get("last") == last)
    fresh = newest == trained and same and (run_dir / f"{SELECTED_POLICY}.json").is_file()
    return chosen if fresh else None


def _read_selection(run_dir: Path) -> dict[str, Any]:
    """``selection.json`` of a run ({} when missing or unreadable)."""
    try:
        record = json.loads((run_dir / SELECTION_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def evaluated_episodes(experiment: Experiment, run_dir: Path, trained: int | None) -> int | None:
    """Training episodes of the policy the evaluations are of: the checkpoint's, or the selected snapshot's."""
    if experiment.select_episodes:
        return selected_episode(run_dir, trained, experiment.select_episodes, experiment.select_split,
                                experiment.select_last)
    return trained


def eval_command(experiment: Experiment, run: Run, split: str) -> list[str]:
    policy = run.dir / f"{SELECTED_POLICY}.json" if experiment.select_episodes else run.dir
    return [sys.executable, "-m", "kuka_rl.cli", "evaluate", "--checkpoint", str(policy), "--split", split,
            "--episodes", str(experiment.eval_episodes), "--seed", "0", "--json", str(eval_path(run.dir, split))]


def select_command(experiment: Experiment, run: Run) -> list[str]:
    split = ["--split", experiment.select_split] if experiment.select_split else []
    last = ["--last", str(experiment.select_last)] if experiment.select_last else []
    return [sys.executable, "-m", "kuka_rl.cli", "select", str(run.dir), "--episodes",
            str(experiment.select_episodes), *split, *last]


def command(experiment: Experiment, run: Run) -> list[str]:
    base = [sys.executable, "-m", "kuka_rl.cli", "train", "--out", str(run.dir),
            "--config", str(method_config_path(run.method))]
    if run.action == "resume":
        # `train --resume` uses the run's saved config (--config is required but not applied): pass the episodes to add
        return base + ["--resume", "--episodes", str(experiment.episodes - run.done)]
    cmd = base + ["--episodes", str(experiment.episodes), "--seed", str(run.seed)]
    overrides = {**experiment.overrides, **experiment.method_overrides.get(run.method, {})}
    for key, value in overrides.items():
        cmd += ["--set", f"{key}={json.dumps(value)}"]  # JSON is YAML: the CLI's load_yaml reads it back
    return cmd


# ======================================================================================== running


def _read_wallclock(run_dir: Path) -> float:
    try:
        return float(json.loads((run_dir / WALLCLOCK).read_text())["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0.0


def _add_wallclock(run_dir: Path, seconds: float) -> None:
    if run_dir.is_dir():
        (run_dir / WALLCLOCK).write_text(json.dumps({"seconds": _read_wallclock(run_dir) + seconds}) + "\n")


def _thread_env() -> dict[str, str]:
    """N runs share the cores: one math thread each, unless the caller's environment says otherwise."""
    return {var: os.environ.get(var, "1") for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}


def _stages(experiment: Experiment, run: Run) -> list[tuple[str, list[str]]]:
    """(stage, command) pairs for a run: its training (unless skipped), its selection, then its evaluations."""
    stages = [] if run.action == "skip" else [("train", command(experiment, run))]
    stages += [("select", select_command(experiment, run))] if run.select else []
    return stages + [(f"eval {split}", eval_command(experiment, run, split)) for split in run.evals]


@dataclass
class _Job:
    """A run holding a slot: its stages still to run and the one running now."""

    run: Run
    stages: list[tuple[str, list[str]]]
    stage: str = ""

    def next_process(self) -> ProcessSpec:
        self.stage, argv = self.stages.pop(0)
        if self.stage == "train" and self.run.action == "fresh":
            (self.run.dir / WALLCLOCK).unlink(missing_ok=True)
        return ProcessSpec(f"{self.run.label}: {self.stage}", argv, env=_thread_env(), log_file=self.run.log)


def _archive(experiment: Experiment, run: Run, log, status: dict[str, dict[str, Any]]) -> None:
    """A finished run's curves and evaluations into the experiment's ``archive`` folder; a failure is reported,
    recorded in the run's status (the command then exits non-zero) and leaves the run as it is (the archive is
    a copy)."""
    target = archive_dir(experiment, run.method, run.seed)
    if target is None or not (run.dir / "progress.csv").is_file():
        return  # no archive wanted, or the run is known only by its archive
    try:
        archive_run(run.dir, target)
    except (OSError, ValueError) as error:
        log(f"{run.label}: not archived ({error})")
        status.setdefault(run.label, {"status": "ok"})["archive_error"] = str(error)
        return
    status.get(run.label, {}).pop("archive_error", None)


def run_all(experiment: Experiment, runs: list[Run], *, parallel: int, log=print) -> dict[str, dict[str, Any]]:
    """Runs the runs' pending stages (training, then evaluations), at most ``parallel`` runs at once, under
    the launcher's supervision (kuka_rl.devtools.supervise: process groups, no orphans, Ctrl-C / SIGTERM
    stop every child with SIGINT, then SIGTERM, then SIGKILL; KeyboardInterrupt is raised afterwards).

    Returns {label: status} for every run. A failed stage ends its run (later stages are not started).
    """
    status: dict[str, dict[str, Any]] = {}
    jobs: list[_Job] = []
    for run in runs:
        if run.action == "error":
            status[run.label] = {"status": "failed", "error": run.note}
            log(f"FAILED {run.label}: {run.note}")
            continue
        if run.action == "skip":
            status[run.label] = {"status": "skipped", "episodes": run.done}
            if not (run.dir / "checkpoint").exists():
                log(f"skip {run.label}: {run.note}")
            else:
                note = f" ({run.note})" if run.note else ""
                log(f"skip {run.label}: {run.done} episodes already in {run.dir}{note}")
        stages = _stages(experiment, run)
        if stages:
            jobs.append(_Job(run, stages))
        elif run.action == "skip":
            _archive(experiment, run, log, status)
    if not jobs:
        return status
    total, finished = len(jobs), 0
    running: dict[str, _Job] = {}  # process name -> its job

    def next_process(job: _Job) -> ProcessSpec:
        spec = job.next_process()
        running[spec.name] = job
        return spec

    def on_exit(ended: ChildExit) -> ProcessSpec | None:
        nonlocal finished
        job = running.pop(ended.name)
        run, code, seconds = job.run, ended.code, ended.seconds
        if job.stage == "train":
            _add_wallclock(run.dir, seconds)
        if ended.stopped:
            log(f"stopped {run.label} ({job.stage}); its last checkpoint is kept")
            return None
        if code == 0 and job.stage == "train":
            verb = "resumed" if run.action == "resume" else "ran"
            status[run.label] = {"status": "ok", "seconds": seconds}
            log(f"{run.label}: {verb} {experiment.episodes - run.done} episodes in {seconds:.1f} s")
            _archive(experiment, run, log, status)  # the curves now; the evaluations when they are done
        elif code == 0:
            log(f"{run.label}: {job.stage} in {seconds:.1f} s")
        if code == 0 and job.stages:
            return next_process(job)
        finished += 1
        if code == 0:
            status.setdefault(run.label, {"status": "ok"})
            log(f"[{finished}/{total}] {run.label}: done")
            _archive(experiment, run, log, status)
        else:
            status[run.label] = {"status": "failed", "stage": job.stage, "exit_code": code, "log": str(run.log)}
            log(f"[{finished}/{total}] FAILED {run.label}: {job.stage} exit code {code}; log {run.log}")
        return None

    launcher = Launcher([next_process(job) for job in jobs], max_running=parallel, on_exit=on_exit,
                        messages=log, quiet=True)
    launcher.run()
    if launcher.interrupted:
        log("interrupted: rerun the same command to resume")
        raise KeyboardInterrupt
    return status


# ==================================================================================== aggregation


def read_progress(run_dir: Path, budget: int | None = None) -> list[dict[str, str]]:
    """A run folder's (or its archive's) progress rows, the first ``budget`` episodes (a row cut short by a
    killed writer is skipped, as everywhere: kuka_rl.curves.read_progress_rows)."""
    _, rows = read_progress_rows(run_dir)
    return rows if budget is None else [r for r in rows if int(r["episode"]) <= budget]


def episodes_to_reach(successes: list[float], threshold: float, window: int = WINDOW) -> int | None:
    """First episode (1-based) whose trailing ``window`` episodes have success rate >= threshold; None if never."""
    if len(successes) < window:
        return None
    total = sum(successes[:window])
    if total / window >= threshold - 1e-12:
        return window
    for i in range(window, len(successes)):
        total += successes[i] - successes[i - window]
        if total / window >= threshold - 1e-12:
            return i + 1
    return None


def run_metrics(rows: list[dict[str, str]], window: int = WINDOW) -> dict[str, Any]:
    successes = [float(r["success"]) for r in rows]
    tail = successes[-window:]
    metrics: dict[str, Any] = {
        "episodes": len(rows),
        "final_success": sum(tail) / len(tail) if tail else None,
        "cumulative_reward": sum(float(r["reward"]) for r in rows),
    }
    for threshold in THRESHOLDS:
        metrics[f"episodes_to_{round(threshold * 100)}"] = episodes_to_reach(successes, threshold, window)
    return metrics


def _mean_sd(values: list[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    mean = sum(values) / len(values)
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1)) if len(values) > 1 else 0.0
    return mean, sd


def mean_interval(values: list[float], level: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): Student's t interval of the mean over seeds (n >= 2; a width-0 interval for n = 1
    would claim a certainty one seed does not give, so ValueError)."""
    from scipy import stats

    n = len(values)
    if n < 2:
        raise ValueError(f"an interval over seeds needs at least 2 values, got {n}")
    mean = sum(values) / n
    half = stats.t.ppf(0.5 + level / 2, n - 1) * _sample_sd(values) / math.sqrt(n)
    return mean, mean - half, mean + half


def difference_interval(a: list[float], b: list[float], level: float = 0.95) -> tuple[float, float, float]:
    """(mean(b) - mean(a), low, high): Welch's t interval for a difference of means over seeds (unequal
    variances, Welch-Satterthwaite degrees of freedom); both groups need >= 2 values."""
    from scipy import stats

    if len(a) < 2 or len(b) < 2:
        raise ValueError(f"a difference interval needs >= 2 values per group, got {len(a)} and {len(b)}")
    va, vb = _sample_sd(a) ** 2 / len(a), _sample_sd(b) ** 2 / len(b)
    diff = sum(b) / len(b) - sum(a) / len(a)
    if va + vb == 0:
        return diff, diff, diff
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    half = stats.t.ppf(0.5 + level / 2, df) * math.sqrt(va + vb)
    return diff, diff - half, diff + half


def _sample_sd(values: list[float]) -> float:
    mean = sum(values) / len(values)
    return math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))


def aggregate(experiment: Experiment, out: Path, status: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    status = status or {}
    methods: dict[str, Any] = {}
    for method in experiment.methods:
        per_seed: dict[str, Any] = {}
        for seed in experiment.seeds:
            run_dir = out / method / f"seed{seed}"
            entry: dict[str, Any] = {"run_dir": str(run_dir), **status.get(f"{method} seed {seed}", {})}
            archived = None if (run_dir / "checkpoint").exists() else archived_run(experiment, method, seed)
            if archived is not None:
                run_dir, entry["archived"] = archived, str(archived)
            if (run_dir / "progress.csv").is_file() or archived is not None:
                entry.update(run_metrics(read_progress(run_dir, experiment.episodes)))
                entry["wallclock_s"] = _read_wallclock(run_dir) or None
                entry["complete"] = entry["episodes"] >= experiment.episodes and entry.get("status") != "failed"
            else:
                entry["complete"] = False
            if experiment.select_episodes and entry["complete"]:
                entry.update(validation_metrics(run_dir))
            if experiment.eval_episodes and entry["complete"]:
                trained = (archived_trained(experiment, run_dir) if archived is not None else
                           evaluated_episodes(experiment, run_dir, _checkpoint_episodes_or_none(run_dir)))
                entry["eval"] = {split: record for split in experiment.eval_splits
                                 if (record := read_eval(run_dir, split, trained, experiment.eval_episodes))}
            per_seed[str(seed)] = entry
        done = [e for e in per_seed.values() if e["complete"]]
        final_mean, final_sd = _mean_sd([e["final_success"] for e in done])
        summary: dict[str, Any] = {
            "seeds_complete": len(done),
            "seeds": len(experiment.seeds),
            "final_success_mean": final_mean,
            "final_success_sd": final_sd,
            "cumulative_reward_mean": _mean_sd([e["cumulative_reward"] for e in done])[0],
            "wallclock_s_mean": _mean_sd([e["wallclock_s"] for e in done if e.get("wallclock_s")])[0],
        }
        for threshold in THRESHOLDS:
            key = f"episodes_to_{round(threshold * 100)}"
            reached = [e[key] for e in done if e[key] is not None]
            summary[f"{key}_mean"] = _mean_sd(reached)[0]
            summary[f"{key}_reached"] = len(reached)
        for key in (f"validation_to_{round(t * 100)}" for t in THRESHOLDS) if experiment.select_episodes else ():
            reached = [e[key] for e in done if e.get(key) is not None]
            summary[f"{key}_mean"], summary[f"{key}_reached"] = _mean_sd(reached)[0], len(reached)
        if experiment.eval_episodes:
            summary["eval"] = {split: _eval_summary([e["eval"][split] for e in done if split in e.get("eval", {})])
                               for split in experiment.eval_splits}
        if method in experiment.reference:
            summary["reference"] = experiment.reference[method]
        methods[method] = {"summary": summary, "runs": per_seed}
    return {"name": experiment.name, "episodes": experiment.episodes, "seeds": experiment.seeds,
            "overrides": experiment.overrides, "method_overrides": experiment.method_overrides,
            "window": WINDOW, "eval_episodes": experiment.eval_episodes,
            "eval_splits": experiment.eval_splits if experiment.eval_episodes else [], "methods": methods}


def validation_metrics(run_dir: Path) -> dict[str, Any]:
    """From ``selection.json``: the greedy validation success of every snapshot (a learning curve without
    exploration noise) and the first snapshot episode reaching each threshold (None: never)."""
    try:
        curve = [(int(c["episode"]), int(c["successes"]) / int(c["episodes"]))
                 for c in _read_selection(run_dir)["candidates"]]
    except (ValueError, KeyError, TypeError, ZeroDivisionError):
        return {}
    metrics: dict[str, Any] = {"validation_curve": curve}
    for threshold in THRESHOLDS:
        metrics[f"validation_to_{round(threshold * 100)}"] = next((e for e, r in curve if r >= threshold), None)
    return metrics


def _checkpoint_episodes_or_none(run_dir: Path) -> int | None:
    try:
        return checkpoint_episodes(run_dir)
    except ValueError:
        return None


def _eval_summary(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate over seeds (mean, sd) and the Wilson 95 % interval of all their episodes pooled."""
    mean, sd = _mean_sd([float(r["success_rate"]) for r in records])
    successes, episodes = sum(int(r["successes"]) for r in records), sum(int(r["episodes"]) for r in records)
    return {"seeds": len(records), "success_mean": mean, "success_sd": sd, "successes": successes,
            "episodes": episodes, "interval_95": list(wilson_interval(successes, episodes)) if episodes else None}


def _fmt_episodes(mean: float | None, reached: int, n: int) -> str:
    if mean is None:
        return "never"
    text = f"{mean:.0f}"
    return text if reached == n else f"{text} ({reached}/{n} seeds)"


SPLIT_TITLES = {"default": "training objects", "train": "training split", "test": "held-out objects"}


def _fmt_eval(e: dict[str, Any] | None, n: int) -> str:
    if not e or e["success_mean"] is None:
        return "n/a"
    lo, hi = e["interval_95"]
    seeds = "" if e["seeds"] == n else f", {e['seeds']}/{n} seeds"
    return f"{e['success_mean']:.3f} ± {e['success_sd']:.3f} [{lo:.2f}, {hi:.2f}{seeds}]"


def markdown_table(results: dict[str, Any]) -> str:
    splits = results.get("eval_splits") or []
    with_reference = any("reference" in m["summary"] for m in results["methods"].values())
    header = ["method"] + (["report"] if with_reference else []) + ["seeds", "final training success (mean ± sd)"]
    header += [f"eval, {SPLIT_TITLES.get(split, split)}" for split in splits]
    header += ["cumulative reward", "episodes to 50 %", "episodes to 90 %", "wall-clock per run (s)"]
    selected = any("validation_to_50_mean" in m["summary"] for m in results["methods"].values())
    header += ["greedy validation: episodes to 50 % / 90 %"] if selected else []
    intro = (f"Experiment `{results['name']}`: {results['episodes']} episodes per run, seeds {results['seeds']}; "
             f"final training success over the last {results['window']} training episodes (with exploration), "
             f"episodes to reach a running {results['window']}-episode success rate.")
    if splits:
        intro += (f" Evaluation: {results['eval_episodes']} episodes per run and split without exploration noise, "
                  "success mean ± sd over seeds [Wilson 95 % interval of the pooled episodes].")
    lines = [intro, "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for method, entry in results["methods"].items():
        s = entry["summary"]
        n = s["seeds_complete"]
        final = "n/a"
        if s["final_success_mean"] is not None:
            final = f"{s['final_success_mean']:.3f} ± {s['final_success_sd']:.3f}"
        row = [method] + ([s.get("reference", "")] if with_reference else []) + [f"{n}/{s['seeds']}", final]
        row += [_fmt_eval(s.get("eval", {}).get(split), n) for split in splits]
        row.append("n/a" if s["cumulative_reward_mean"] is None else f"{s['cumulative_reward_mean']:.1f}")
        for key in ("episodes_to_50", "episodes_to_90"):
            row.append(_fmt_episodes(s[f"{key}_mean"], s[f"{key}_reached"], n) if n else "n/a")
        row.append("n/a" if s["wallclock_s_mean"] is None else f"{s['wallclock_s_mean']:.1f}")
        if selected:
            row.append(" / ".join(_fmt_episodes(s.get(f"validation_to_{t}_mean"),
                                                s.get(f"validation_to_{t}_reached", 0), n) if n else "n/a"
                                  for t in (50, 90)))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def write_results(results: dict[str, Any], out: Path) -> str:
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    table = markdown_table(results)
    (out / "results.md").write_text(table)
    return table


def run_experiment(path: str | Path, out: str | Path | None = None, parallel: int | None = None,
                   log=print) -> tuple[dict[str, Any], int]:
    """Runs (or resumes) an experiment file and aggregates it; returns (results, number of runs that failed or
    could not be archived)."""
    experiment = load_experiment(path)
    out = Path(out) if out else Path("runs") / "experiments" / experiment.name
    workers = parallel or experiment.workers()
    runs = plan(experiment, out)
    pending = sum(r.action in ("fresh", "resume") for r in runs)
    log(f"experiment {experiment.name}: {len(runs)} runs ({pending} to run, {len(runs) - pending} skipped or "
        f"unusable), {experiment.episodes} episodes each, {workers} at once, into {out}")
    status = run_all(experiment, runs, parallel=workers, log=log)
    results = aggregate(experiment, out, status)
    log(write_results(results, out))
    log(f"results: {out / 'results.md'}, {out / 'results.json'}")
    failed = sum(s["status"] == "failed" or "archive_error" in s for s in status.values())
    return results, failed


def report_experiment(path: str | Path, out: str | Path | None = None, log=print) -> dict[str, Any]:
    """Aggregates what an experiment has so far without running anything (a study that runs for days):
    one line per run (episodes done of the budget, evaluated or not), then results.json/md as far as done."""
    experiment = load_experiment(path, check_overrides=False)
    out = Path(out) if out else Path("runs") / "experiments" / experiment.name
    results = aggregate(experiment, out)
    complete = 0
    for method, entry in results["methods"].items():
        for seed, run in entry["runs"].items():
            done = run.get("episodes", 0)
            complete += bool(run["complete"])
            evals = ", evaluated" if run.get("eval") and len(run["eval"]) == len(experiment.eval_splits) else ""
            log(f"{method} seed {seed}: {done}/{experiment.episodes} episodes"
                + (f" in {run['wallclock_s']:.0f} s" if run.get("wallclock_s") else "") + evals)
    total = len(experiment.methods) * len(experiment.seeds)
    log(f"{complete}/{total} runs complete")
    log(write_results(results, out))
    return results

