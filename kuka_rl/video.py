"""Videos of episodes: what a policy does, not only its success rate (`kuka_rl evaluate/demo --video`).

Frames come from PyBullet's CPU renderer (`ER_TINY_RENDERER`: no GPU, no display) through the env's
`frame_hook`, which runs between physics steps; rendering reads the world and never steps it, so an
episode's rewards and observations are the same with and without a recorder (tests/test_video.py).
The file's extension picks the format: `.gif` (Pillow) or `.mp4` (ffmpeg from the imageio-ffmpeg package),
both written with imageio.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from kuka_rl.task import ACTION_REPEAT, MAX_STEPS
from kuka_rl.training.episode import Episode, Policy, rollout

VIDEO_SUFFIXES = (".gif", ".mp4")
MAX_FRAME_SIDE = 1920
#: A third-person view of the arm, the table, the tray and the object (target, distance, yaw, pitch).
CAMERA_TARGET = (0.35, 0.05, 0.25)
CAMERA_DISTANCE = 1.6
CAMERA_YAW = 50.0
CAMERA_PITCH = -35.0
CAMERA_FOV = 45.0
#: How long an episode's last frame (labelled with its outcome) stays on screen.
OUTCOME_HOLD_S = 1.0
#: The fastest frame rate a file may ask for. A GIF counts each frame's delay in 1/100 s, and browsers and
#: most players show a delay under 2/100 s as 1/10 s, so above 50 fps a GIF plays slower, not faster (1000
#: fps rounds to no delay at all, shown at about 10 fps); an MP4 shares the bound, so the option means the
#: same for both formats. It also bounds the frames that hold an episode's outcome (OUTCOME_HOLD_S * fps).
MAX_FPS = 50
#: Colours of a GIF: one palette for the whole clip keeps still pixels identical from frame to frame,
#: so the GIF stores only what moved.
GIF_COLORS = 128
TEXT_COLOR = (255, 255, 255)
SUCCESS_COLOR = (80, 230, 80)
FAILURE_COLOR = (255, 90, 90)


class VideoError(ValueError):
    """A video option or output file that cannot work (the CLI exits 2 with this message)."""


@dataclass(frozen=True)
class VideoSettings:
    """What is recorded: the first ``episodes`` episodes, ``size`` = (width, height) pixels,
    ``frames_per_action`` frames while each action's physics runs (and as often during the grasp)."""

    episodes: int = 3
    size: tuple[int, int] = (320, 240)
    frames_per_action: int = 2
    fps: int = 10

    def __post_init__(self) -> None:
        for name in ("episodes", "frames_per_action", "fps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise VideoError(f"video {name} must be an integer >= 1, got {value!r}")
        if self.fps > MAX_FPS:
            raise VideoError(f"video fps {self.fps}: at most {MAX_FPS} (a GIF's frame delay counts in 1/100 s "
                             "and players show one under 2/100 s as 1/10 s)")
        if self.frames_per_action > ACTION_REPEAT:
            raise VideoError(f"video frames_per_action {self.frames_per_action}: an action has only "
                             f"{ACTION_REPEAT} physics steps")
        width, height = self.size
        if not (16 <= width <= MAX_FRAME_SIDE and 16 <= height <= MAX_FRAME_SIDE):
            raise VideoError(f"video size {width}x{height}: each side must be 16..{MAX_FRAME_SIDE} pixels")


def parse_frame_size(text: str) -> tuple[int, int]:
    """``"320x240"`` -> (320, 240)."""
    width, sep, height = text.lower().partition("x")
    try:
        size = (int(width), int(height))
    except ValueError:
        size = None
    if not sep or size is None:
        raise VideoError(f"frame size must be WIDTHxHEIGHT, e.g. 320x240, got {text!r}")
    return size


def check_video_path(path: str | Path, size: tuple[int, int] = (320, 240)) -> Path:
    """The output file, checked before any episode runs: known extension, writable folder, encoder present."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise VideoError(f"video file {str(path)!r}: unknown extension {path.suffix!r}, expected .gif or .mp4")
    folder = path.parent
    if not folder.is_dir():
        raise VideoError(f"video file {str(path)!r}: folder {str(folder)!r} does not exist")
    if path.is_dir() or not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise VideoError(f"video file {str(path)!r} cannot be written")
    if importlib.util.find_spec("imageio") is None:
        raise VideoError("videos need imageio: pip install imageio==2.38.1 (requirements.txt)")
    if suffix == ".mp4":
        if importlib.util.find_spec("imageio_ffmpeg") is None:
            raise VideoError(f"{str(path)!r}: .mp4 needs ffmpeg: pip install imageio-ffmpeg==0.8.2 "
                             "(requirements.txt), or write a .gif")
        if size[0] % 2 or size[1] % 2:
            raise VideoError(f"video size {size[0]}x{size[1]}: .mp4 needs an even width and height")
    return path


class VideoRecorder:
    """Records the first ``settings.episodes`` episodes run through ``rollout`` and writes them to ``path``.

    Use ``recorder.rollout`` where ``kuka_rl.training.episode.rollout`` would be called (same arguments,
    same result); later episodes run unrecorded. ``save()`` writes the file.
    """

    def __init__(self, path: str | Path, settings: VideoSettings | None = None) -> None:
        self.settings = settings or VideoSettings()
        self.path = check_video_path(path, self.settings.size)
        self.frames: list[np.ndarray] = []
        self.labels: list[str] = []  # each frame's label, as drawn on it
        self.episodes_recorded = 0
        self._physics_stride = max(1, ACTION_REPEAT // self.settings.frames_per_action)
        self._font: Any = None

    @property
    def recording(self) -> bool:
        return self.episodes_recorded < self.settings.episodes

    def rollout(self, env: Any, policy: Policy, *, seed: int | None = None, options: dict[str, Any] | None = None,
                on_step: Callable[[], None] | None = None,
                reset_policy: Callable[[], None] | None = None) -> tuple[Episode, dict[str, Any]]:
        """``rollout(env, policy, ...)``, rendering frames while it runs if more episodes are wanted."""
        if not self.recording:
            return rollout(env, policy, seed=seed, options=options, on_step=on_step, reset_policy=reset_policy)
        raw: list[tuple[int, bool, np.ndarray]] = []  # (step being run, grasping, frame) before labels are known
        progress = {"step": 0, "physics": 0}

        def capture() -> None:
            # past the action's physics steps (one only for the last action) the scripted grasp is running
            action_steps = 1 if progress["step"] == MAX_STEPS else ACTION_REPEAT
            raw.append((progress["step"], progress["physics"] > action_steps, self._render(env)))

        def after_reset() -> None:
            capture()
            progress["step"] = 1
            if reset_policy is not None:
                reset_policy()

        def after_step() -> None:
            progress["step"] += 1
            progress["physics"] = 0
            if on_step is not None:
                on_step()

        def between_physics_steps() -> None:
            progress["physics"] += 1
            if progress["physics"] % self._physics_stride == 0:
                capture()

        env.frame_hook = between_physics_steps
        try:
            episode, info = rollout(env, policy, seed=seed, options=options, on_step=after_step,
                                    reset_policy=after_reset)
            final = self._render(env)
        finally:
            env.frame_hook = None
        self.episodes_recorded += 1
        self._add_episode(raw, final, episode)
        return episode, info

    def save(self) -> Path:
        """Writes the recorded frames (at least one episode) to ``path``, replacing it only once complete."""
        if not self.frames:
            raise VideoError(f"no episode was recorded for {str(self.path)!r}")
        import imageio.v3 as iio

        partial = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix.lower()}")
        try:
            if self.path.suffix.lower() == ".gif":
                frames = shared_palette(self.frames, GIF_COLORS)
                iio.imwrite(partial, frames, plugin="pillow", extension=".gif",
                            duration=round(1000 / self.settings.fps), loop=0, optimize=True)
            else:
                iio.imwrite(partial, np.stack(self.frames), plugin="FFMPEG", extension=".mp4",
                            fps=self.settings.fps, macro_block_size=2)
            os.replace(partial, self.path)
        finally:
            partial.unlink(missing_ok=True)
        return self.path

    # ------------------------------------------------------------------------------- frames
    def _render(self, env: Any) -> np.ndarray:
        width, height = self.settings.size
        client = env.physics_client
        view = p.computeViewMatrixFromYawPitchRoll(CAMERA_TARGET, CAMERA_DISTANCE, CAMERA_YAW, CAMERA_PITCH, 0, 2,
                                                   physicsClientId=client)
        projection = p.computeProjectionMatrixFOV(CAMERA_FOV, width / height, 0.05, 5.0, physicsClientId=client)
        _, _, rgba, _, _ = p.getCameraImage(width, height, view, projection, renderer=p.ER_TINY_RENDERER,
                                            physicsClientId=client)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def _add_episode(self, raw: list[tuple[int, bool, np.ndarray]], final: np.ndarray, episode: Episode) -> None:
        title = f"episode {self.episodes_recorded}  object {episode.object_id}"
        for step, grasping, frame in raw:
            self._append(self._label(frame, f"{title}  step {step}/{MAX_STEPS}" + "  grasp" * grasping))
        outcome = ("grasped", SUCCESS_COLOR) if episode.success else ("missed", FAILURE_COLOR)
        last = self._label(final, f"{title}  step {len(episode)}/{MAX_STEPS}", outcome)
        for _ in range(max(1, round(OUTCOME_HOLD_S * self.settings.fps))):
            self._append(last)

    def _append(self, labelled: tuple[np.ndarray, str]) -> None:
        self.frames.append(labelled[0])
        self.labels.append(labelled[1])

    def _label(self, frame: np.ndarray, text: str, outcome: tuple[str, tuple[int, int, int]] | None = None
               ) -> tuple[np.ndarray, str]:
        from PIL import Image, ImageDraw, ImageFont

        if self._font is None:
            self._font = ImageFont.load_default(size=max(9, self.settings.size[1] // 18))
        image = Image.fromarray(frame)
        draw = ImageDraw.Draw(image, "RGBA")
        pad = 3
        _, _, text_w, text_h = draw.textbbox((pad, pad), text, font=self._font)
        band_h = text_h + pad
        draw.rectangle((0, 0, image.width, band_h), fill=(0, 0, 0, 150))
        draw.text((pad, pad), text, fill=TEXT_COLOR, font=self._font)
        if outcome is not None:
            word, color = outcome
            draw.text((min(text_w + 3 * pad, image.width - pad), pad), word, fill=color, font=self._font)
            text = f"{text}  {word}"
        return np.asarray(image), text


def shared_palette(frames: list[np.ndarray], colors: int) -> np.ndarray:
    """The frames reduced to one palette of ``colors`` colours, without dithering (a smaller, steadier GIF).

    The label colours are kept exactly: a median cut over the scene would shift them.
    """
    from PIL import Image

    fixed = (TEXT_COLOR, SUCCESS_COLOR, FAILURE_COLOR)
    sample = frames[:: max(1, len(frames) // 24)]
    scene = Image.fromarray(np.concatenate(sample, axis=0)).quantize(colors=colors - len(fixed),
                                                                     method=Image.Quantize.MEDIANCUT)
    palette = Image.new("P", (1, 1))
    palette.putpalette(scene.getpalette()[: 3 * (colors - len(fixed))] + [c for rgb in fixed for c in rgb])
    return np.stack([np.asarray(Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE)
                                .convert("RGB")) for f in frames])
