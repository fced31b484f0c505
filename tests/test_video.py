"""Videos: recording never changes an episode, files come out readable and labelled, bad output fails early."""

import importlib
import importlib.util

import imageio.v3 as iio
import numpy as np
import pytest
import torch

from kuka_rl.cli import main
from kuka_rl.envs import KukaGraspEnv
from kuka_rl.envs.kuka_grasp_env import GRASP_CLOSE_STEPS, GRASP_LIFT_STEPS
from kuka_rl.envs.scripted import scripted_action
from kuka_rl.task import ACTION_REPEAT
from kuka_rl.training.episode import rollout
from kuka_rl.video import (
    FAILURE_COLOR,
    MAX_FPS,
    SUCCESS_COLOR,
    VideoError,
    VideoRecorder,
    VideoSettings,
    check_video_path,
    parse_frame_size,
)

torch.set_num_threads(1)

TINY = VideoSettings(episodes=3, size=(64, 48), frames_per_action=4, fps=5)
#: Under the scripted policy seed 4 grasps its object (a full close and lift), seed 0's lift is cut short
#: as futile, seed 8 never gets low enough to grasp (8 actions) and seed 1 runs unrecorded.
SEEDS = (4, 0, 8, 1)


def test_recording_does_not_change_the_episodes(tmp_path):
    plain_env, recorded_env = KukaGraspEnv(), KukaGraspEnv()
    recorder = VideoRecorder(tmp_path / "clip.gif", TINY)
    try:
        plain = [rollout(plain_env, scripted_action, seed=seed) for seed in SEEDS]
        recorded, frames_after = [], []
        for seed in SEEDS:
            recorded.append(recorder.rollout(recorded_env, scripted_action, seed=seed))
            frames_after.append(len(recorder.frames))
    finally:
        plain_env.close()
        recorded_env.close()
    assert [ep.success for ep, _ in plain] == [True, False, False, False]
    assert [len(ep) for ep, _ in plain][2] == 8
    for (ep, info), (ep_rec, info_rec) in zip(plain, recorded, strict=True):
        for key in ("obs", "action", "reward", "next_obs", "done"):
            np.testing.assert_array_equal(getattr(ep, key), getattr(ep_rec, key), err_msg=key)
        assert ep.object_id == ep_rec.object_id
        np.testing.assert_array_equal(info["features"], info_rec["features"])
    assert recorder.episodes_recorded == 3 and frames_after[3] == frames_after[2]  # the fourth ran unrecorded
    assert recorded_env.frame_hook is None
    # frames inside every action (4 per 80 physics steps) and as often through the grasp's 1,000 steps
    per_grasp = TINY.frames_per_action * (GRASP_CLOSE_STEPS + GRASP_LIFT_STEPS) // ACTION_REPEAT
    assert frames_after[0] >= 1 + TINY.frames_per_action * len(recorded[0][0]) + per_grasp
    assert recorder.frames[0].shape == (48, 64, 3)
    first = recorder.labels[: frames_after[0]]  # the grasping episode: every step, then the grasp, then the outcome
    object_id = recorded[0][0].object_id
    assert first[0] == f"episode 1  object {object_id}  step 0/8"
    assert {f"episode 1  object {object_id}  step {k}/8" for k in range(1, 8)} <= set(first)
    assert f"episode 1  object {object_id}  step 7/8  grasp" in first
    assert first[-1] == f"episode 1  object {object_id}  step 7/8  grasped"
    assert recorder.labels[frames_after[1] - 1].endswith("missed")
    assert recorder.labels[frames_after[2] - 1] == f"episode 3  object {recorded[2][0].object_id}  step 8/8  missed"


def test_gif_frames_are_labelled_with_the_outcome(tmp_path):
    env = KukaGraspEnv()
    try:
        recorder = VideoRecorder(tmp_path / "clip.gif", VideoSettings(episodes=2, size=(320, 64)))
        outcomes = [recorder.rollout(env, scripted_action, seed=seed)[0].success for seed in (4, 0)]
    finally:
        env.close()
    assert outcomes == [True, False]
    frames = iio.imread(recorder.save())[..., :3]
    assert frames.shape[1:] == (64, 320, 3) and len(frames) > 10

    def shows(color, frame):
        return bool(np.any(np.all(frame[:16] == color, axis=-1)))

    assert any(shows(SUCCESS_COLOR, f) for f in frames) and any(shows(FAILURE_COLOR, f) for f in frames)
    assert not shows(SUCCESS_COLOR, frames[0]) and shows(FAILURE_COLOR, frames[-1])  # the outcome ends an episode


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is None, reason="imageio-ffmpeg not installed")
def test_mp4_holds_every_frame(tmp_path):
    env = KukaGraspEnv()
    try:
        recorder = VideoRecorder(tmp_path / "clip.mp4", VideoSettings(episodes=1, size=(64, 48), frames_per_action=1))
        recorder.rollout(env, scripted_action, seed=0)
    finally:
        env.close()
    frames = iio.imread(recorder.save(), plugin="FFMPEG")
    assert frames.shape == (len(recorder.frames), 48, 64, 3)


def test_a_gif_at_the_fastest_frame_rate_keeps_its_frame_delay(tmp_path):
    """GIF delays count in 1/100 s and players slow delays under 2/100 s down to 1/10 s: MAX_FPS is the
    fastest rate whose delay a GIF stores as asked."""
    from PIL import Image

    with pytest.raises(VideoError, match=f"at most {MAX_FPS}"):
        VideoSettings(fps=1000)  # 1 ms a frame: stored as no delay, played at about 10 fps
    recorder = VideoRecorder(tmp_path / "fast.gif", VideoSettings(size=(64, 48), fps=MAX_FPS))
    recorder.frames = [np.full((48, 64, 3), shade, np.uint8) for shade in (0, 120, 240)]
    with Image.open(recorder.save()) as gif:
        assert gif.n_frames == 3 and gif.info["duration"] == 1000 // MAX_FPS == 20


def test_bad_outputs_and_options_are_clear_errors(tmp_path, monkeypatch):
    with pytest.raises(VideoError, match="unknown extension '.avi'"):
        check_video_path(tmp_path / "clip.avi")
    with pytest.raises(VideoError, match="does not exist"):
        check_video_path(tmp_path / "missing" / "clip.gif")
    (tmp_path / "folder.gif").mkdir()
    with pytest.raises(VideoError, match="cannot be written"):
        check_video_path(tmp_path / "folder.gif")
    with pytest.raises(VideoError, match="even width and height"):
        check_video_path(tmp_path / "clip.mp4", (65, 48))
    assert parse_frame_size("320x240") == (320, 240) and parse_frame_size("64X48") == (64, 48)
    for text in ("320", "axb", "320x"):
        with pytest.raises(VideoError, match="WIDTHxHEIGHT"):
            parse_frame_size(text)
    for bad in ({"size": (8, 48)}, {"frames_per_action": 0}, {"frames_per_action": 81}, {"episodes": 0},
                {"fps": 1.5}, {"fps": MAX_FPS + 1}):
        with pytest.raises(VideoError):
            VideoSettings(**bad)
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "imageio_ffmpeg" else real_find_spec(name, *a))
    with pytest.raises(VideoError, match="pip install imageio-ffmpeg"):
        check_video_path(tmp_path / "clip.mp4")
    check_video_path(tmp_path / "clip.gif")  # a GIF needs no ffmpeg


VIDEO = ["--video-episodes", "1", "--video-size", "64x48", "--frames-per-action", "1"]
SETS = ["--set", "learner_node.batch_size=4", "--set", "learner_node.warmup_steps=3",
        "--set", "learner_node.tensorboard=false", "--set", "learner_node.agent_params.hidden_sizes=[8]"]


def test_evaluate_records_runs_checkpoints_policies_and_shipped_with_the_same_results(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--config", "config/ddpg_per_ger.yaml", "--episodes", "1", "--out", str(run), *SETS]) == 0
    assert main(["export", "--checkpoint", str(run), "--out", str(tmp_path / "policy")]) == 0
    capsys.readouterr()
    sources = (str(run), str(run / "checkpoint" / "checkpoint.json"), str(tmp_path / "policy.json"), "shipped")
    for index, source in enumerate(sources):
        evaluate = ["evaluate", "--checkpoint", source, "--split", "test", "--episodes", "2"]
        assert main(evaluate) == 0
        report = capsys.readouterr().out
        clip = tmp_path / f"clip{index}.gif"
        assert main([*evaluate, "--video", str(clip), *VIDEO]) == 0
        out = capsys.readouterr().out
        assert out.startswith(report) and f"wrote {clip} (1 episode," in out  # same numbers with a video
        assert iio.imread(clip).shape[1:3] == (48, 64)


def test_demo_records_the_scripted_policy(tmp_path, capsys):
    clip = tmp_path / "demo.gif"
    assert main(["demo", "--episodes", "2", "--seed", "3", "--video", str(clip), *VIDEO]) == 0
    out = capsys.readouterr().out
    assert "scripted policy: success" in out and f"wrote {clip} (1 episode," in out
    assert iio.imread(clip).shape[1:3] == (48, 64)


def _refuse(*_args, **_kwargs):
    raise AssertionError("an episode ran before the video file was checked")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--checkpoint", "shipped", "--video", "{tmp}/missing/clip.gif"], "does not exist"),
        (["evaluate", "--checkpoint", "shipped", "--video", "{tmp}/clip.avi"], "unknown extension '.avi'"),
        (["evaluate", "--checkpoint", "shipped", "--video-size", "64x48"], "--video-size needs --video FILE"),
        (["evaluate", "--checkpoint", "shipped", "--episodes", "2", "--video", "{tmp}/c.gif",
          "--video-episodes", "3"], "--video-episodes 3 is more than --episodes 2"),
        (["evaluate", "--checkpoint", "shipped", "--video", "{tmp}/c.gif", "--video-size", "320"], "WIDTHxHEIGHT"),
        (["demo", "--video", "{tmp}/missing/clip.mp4"], "does not exist"),
        (["demo", "--video", "{tmp}/clip.webm"], "unknown extension"),
        (["demo", "--frames-per-action", "0"], "--frames-per-action"),
        (["evaluate", "--checkpoint", "shipped", "--video", "{tmp}/c.gif", "--video-fps", "100000"],
         f"video fps 100000: at most {MAX_FPS}"),
    ],
)
def test_bad_video_commands_fail_before_any_episode(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(importlib.import_module("kuka_rl.training.evaluate"), "load_acting_policy", _refuse)
    monkeypatch.setattr("kuka_rl.envs.KukaGraspEnv", _refuse)
    with pytest.raises(SystemExit) as exc:
        main([arg.replace("{tmp}", str(tmp_path)) for arg in argv])
    assert exc.value.code == 2 and message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_evaluate_video_of_a_bad_checkpoint_or_into_a_folder_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--checkpoint", str(tmp_path / "no_run"), "--video", str(tmp_path / "clip.gif")])
    assert exc.value.code == 2 and "checkpoint" in (err := capsys.readouterr().err) and "does not exist" in err
    assert not (tmp_path / "clip.gif").exists()
    (tmp_path / "in_the_way.gif").mkdir()
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--checkpoint", "shipped", "--episodes", "1", "--video", str(tmp_path / "in_the_way.gif")])
    assert exc.value.code == 2 and "cannot be written" in capsys.readouterr().err
