"""Videos of any env: MP4 files (H.264, optional mono AAC track) and TensorBoard GIF clips.

* :func:`write_video`: RGB frames (+ mono audio) -> MP4 with imageio-ffmpeg's bundled ffmpeg; written to a
  temporary name beside the target and renamed into place, so a killed or failed write leaves no cut file;
* :func:`video_frames`: decodes an MP4 back to ``(T, H, W, 3)`` uint8 frames (tests, checks);
* :func:`video_has_audio`: whether a file has an audio stream;
* :func:`gif_summary`: a TensorBoard image summary holding an animated GIF whose frame delay plays the clip at
  its rendered rate. (``SummaryWriter.add_video`` goes through moviepy 1.x, which hands imageio a duration in
  seconds that imageio >= 2.28 reads as milliseconds: the GIF carries no delay and viewers play it as fast as
  they like.)
"""

from __future__ import annotations

import errno
import io
import os
import re
import subprocess
import tempfile
import wave
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["ffmpeg_exe", "gif_bytes", "gif_summary", "video_frames", "video_has_audio", "write_video", "write_wav"]


def write_wav(path: str | os.PathLike[str], audio: np.ndarray, rate: int) -> None:
    """16-bit mono WAV."""
    pcm = (np.clip(audio, -1.0, 1.0) * 32767).astype("<i2")
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(rate))
        w.writeframes(pcm.tobytes())


def ffmpeg_exe() -> str:
    """imageio-ffmpeg's bundled ffmpeg binary (clear error if the package is missing)."""
    try:
        import imageio_ffmpeg
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RuntimeError("video=true needs imageio-ffmpeg: python -m pip install imageio-ffmpeg") from exc
    return imageio_ffmpeg.get_ffmpeg_exe()


def write_video(
    path: str | os.PathLike[str],
    frames: Sequence[np.ndarray],
    fps: float,
    audio: np.ndarray | None = None,
    rate: int = 22050,
) -> Path:
    """Write RGB frames (H, W, 3 ``uint8``) as H.264 MP4 at ``fps``, muxed with ``audio`` (mono float) as AAC.

    Atomic: ffmpeg writes ``.<name>.tmp-<pid>.mp4`` beside ``path``, which replaces ``path`` only once ffmpeg has
    finished; on any failure the temporary file is removed and ``path`` is left as it was. Runs the bundled ffmpeg
    (the command of ``imageio_ffmpeg.write_frames``) and checks its exit status: a full or read-only disk raises
    that ``OSError`` naming ``path``, any other failure a ``RuntimeError`` with ffmpeg's message (imageio-ffmpeg
    only prints them and returns)."""
    from fractions import Fraction

    if not len(frames):
        raise ValueError("no frames to write")
    path = Path(path)
    h, w = frames[0].shape[:2]
    tmp_video = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix or '.mp4'}")
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [
                ffmpeg_exe(),
                "-y",
                "-f",
                "rawvideo",
                "-vcodec",
                "rawvideo",
                "-s",
                f"{w}x{h}",
                "-pix_fmt",
                "rgb24",
                "-r",
                str(Fraction(fps).limit_denominator()),
                "-i",
                "-",
            ]
            out = ["-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", "20"]
            if w % 2 or h % 2:  # yuv420p needs even sizes (imageio-ffmpeg's macro_block_size=2)
                out += ["-vf", f"scale={w + w % 2}:{h + h % 2}"]
            if audio is not None:
                audio_path = str(Path(tmp) / "audio.wav")
                write_wav(audio_path, audio, rate)
                cmd += ["-i", audio_path]
                out += ["-acodec", "aac", "-map", "0:v:0", "-map", "1:a:0", "-shortest"]
            log_path = Path(tmp) / "ffmpeg.log"
            with open(log_path, "wb") as log_file:
                p = subprocess.Popen(
                    [*cmd, *out, "-v", "error", "-f", "mp4", str(tmp_video)],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.DEVNULL,
                    stderr=log_file,
                )
                try:
                    for frame in frames:
                        p.stdin.write(np.ascontiguousarray(frame[..., :3], dtype=np.uint8).tobytes())
                    p.stdin.close()
                except BrokenPipeError:  # ffmpeg ended early: its exit status and message say why
                    pass
                except BaseException:  # a frame that fails (or Ctrl-C): stop ffmpeg, keep nothing
                    p.kill()
                    raise
                finally:
                    try:
                        p.stdin.close()  # (again: harmless) ffmpeg ends at the end of its input
                    except OSError:
                        pass
                    code = p.wait()
            if code != 0:
                message = log_path.read_text(errors="replace").strip()
                for code_ in (errno.ENOSPC, errno.EROFS, errno.EACCES):
                    if os.strerror(code_) in message:
                        raise OSError(code_, os.strerror(code_), str(path))
                last = message.splitlines()[-1] if message else "no message"
                raise RuntimeError(f"ffmpeg failed writing {path} (exit status {code}): {last}")
        os.replace(tmp_video, path)
    finally:
        tmp_video.unlink(missing_ok=True)
    return path


def video_frames(path: str | os.PathLike[str]) -> np.ndarray:
    """All frames of a video file, decoded: ``(T, H, W, 3)`` uint8 (raises when ffmpeg cannot decode it)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(h, w, 3) for f in reader]
    return np.stack(frames) if frames else np.zeros((0, h, w, 3), dtype=np.uint8)


def video_has_audio(path: str | os.PathLike[str]) -> bool:
    """Whether ``ffmpeg -i path`` lists an audio stream."""
    out = subprocess.run([ffmpeg_exe(), "-hide_banner", "-i", str(path)], capture_output=True, text=True)
    return re.search(r"Stream #\S+.*Audio:", out.stderr) is not None


def gif_bytes(frames: np.ndarray, fps: float) -> bytes:
    """``(T, H, W, 3)`` uint8 frames as an animated, looping GIF whose frames last ``1 / fps`` s each.

    GIF delays count hundredths of a second, so a rate such as 30 fps plays at 1 / 0.03 s = 33.3 fps."""
    from PIL import Image

    frames = np.asarray(frames, dtype=np.uint8)
    if frames.ndim != 4 or frames.shape[0] == 0:
        raise ValueError(f"a clip needs frames (T, H, W, 3), got shape {frames.shape}")
    delay_ms = max(10, int(round(100.0 / float(fps))) * 10)
    images = [Image.fromarray(np.ascontiguousarray(f[..., :3])) for f in frames]
    out = io.BytesIO()
    images[0].save(
        out, format="GIF", save_all=True, append_images=images[1:], duration=delay_ms, loop=0, optimize=False
    )
    return out.getvalue()


def gif_summary(tag: str, frames: np.ndarray, fps: float):
    """A TensorBoard ``Summary`` with ``frames`` as an animated GIF image under ``tag`` (the IMAGES tab)."""
    from tensorboard.compat.proto.summary_pb2 import Summary

    frames = np.asarray(frames, dtype=np.uint8)
    t, h, w = frames.shape[:3]
    image = Summary.Image(height=h, width=w, colorspace=3, encoded_image_string=gif_bytes(frames, fps))
    return Summary(value=[Summary.Value(tag=tag, image=image)])
