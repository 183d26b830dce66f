"""Videos: MP4 files written atomically and decodable (blend_rl.video), TensorBoard clips that play at their rendered
rate, and one ``train/alpha`` point per logging step."""

import io
from collections import Counter

import numpy as np
import pytest
from PIL import Image
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.logging import Logger
from blend_rl.video import gif_bytes, video_frames, write_video


def _clip(t=12, h=36, w=48):
    frames = np.zeros((t, h, w, 3), dtype=np.uint8)
    for k in range(t):
        frames[k, :, : (k + 1) * w // t, 0] = 255  # a red bar that grows: frames differ
    return frames


def _gif_durations(data: bytes) -> list[int]:
    im = Image.open(io.BytesIO(data))
    durations = []
    for k in range(im.n_frames):
        im.seek(k)
        durations.append(im.info.get("duration"))
    return durations


@pytest.mark.parametrize("fps, delay_ms", [(25, 40), (20, 50), (10, 100)])
def test_gif_frames_last_one_over_fps(fps, delay_ms):
    assert _gif_durations(gif_bytes(_clip(), fps)) == [delay_ms] * 12


def test_logger_video_plays_at_its_rendered_rate(tmp_path):
    logger = Logger(tmp_path, ["tensorboard"])
    logger.video("eval/video", _clip(), 7, fps=25)
    logger.close()
    acc = EventAccumulator(str(tmp_path), size_guidance={"images": 0})
    acc.Reload()
    (event,) = acc.Images("eval/video")
    assert event.step == 7 and (event.width, event.height) == (48, 36)
    assert event.encoded_image_string[:6] == b"GIF89a"
    assert _gif_durations(event.encoded_image_string) == [40] * 12  # 12 frames of 1/25 s: 0.48 s, as rendered


def test_write_video_is_atomic_and_decodes(tmp_path):
    path = tmp_path / "performance.mp4"
    write_video(path, list(_clip(t=10, h=360, w=480)), 20)
    frames = video_frames(path)
    assert frames.shape == (10, 360, 480, 3)
    assert abs(int(frames[-1, 100, 400, 0]) - 255) < 40 and int(frames[0, 100, 400, 0]) < 40  # the bar grew

    class Failing(list):
        def __iter__(self):
            yield self[0]
            raise RuntimeError("renderer died")

    old = path.read_bytes()
    with pytest.raises(RuntimeError, match="renderer died"):
        write_video(path, Failing(_clip(t=4, h=360, w=480)), 20)
    assert path.read_bytes() == old  # the previous file stays whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["performance.mp4"]  # no cut temporary file left


@pytest.mark.slow
def test_train_alpha_is_logged_once_per_logging_step(tmp_path):
    from conftest import compose_config

    from blend_rl.run import run

    run(
        compose_config(
            [
                "experiment=sac_gym",
                "algo=soft_q",
                "env=taxi_onehot",
                "algo.hidden=[16,16]",
                "algo.batch_size=16",
                "algo.frames=300",
                "algo.init_random_frames=100",
                "algo.eval_every=100",
                "algo.eval_episodes=1",
                "algo.log_every=100",
                "env.time_limit=30",
                "checkpoint.every=0",
                "collector.frames_per_batch=20",
                "progress=false",
            ]
        ),
        run_dir=tmp_path,
    )
    acc = EventAccumulator(str(tmp_path), size_guidance={"scalars": 0})
    acc.Reload()
    steps = Counter(e.step for e in acc.Scalars("train/alpha"))
    assert steps and max(steps.values()) == 1, steps  # the loss's own "alpha" output is not logged beside it
    assert sorted(steps) == sorted(Counter(e.step for e in acc.Scalars("train/buffer_size")))


def test_player_camera_shows_both_pads_apart_at_480x360():
    """Segmentation render of the default kit from camera="player": each pad's top is seen, well apart from the other
    (from the model's "side" camera the pads, one behind the other, overlap)."""
    import mujoco

    from blend_rl.envs.drumkit.env import DrumKitEnv, player_camera

    def pad_pixels(camera):
        env = DrumKitEnv(render_mode="rgb_array", score=[[0.0, "snare", 90], [0.6, "tom", 90]])
        env.reset(seed=0)
        assert env.render().shape == (360, 480, 3)  # the default frame size
        r = mujoco.Renderer(env.model, 360, 480)
        r.enable_segmentation_rendering()
        r.update_scene(env.data, camera=player_camera(env.kit) if camera == "player" else camera)
        seg = r.render()[..., 0]
        ids = {p: mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, f"pad_{p}") for p in env.pad_names}
        r.close()
        env.close()
        return {p: np.argwhere(seg == i) for p, i in ids.items()}

    def side_counts(px):
        return {p: len(v) for p, v in px.items()}

    player = pad_pixels("player")
    assert all(len(px) > 600 for px in player.values()), {p: len(px) for p, px in player.items()}
    (a, b) = (px.mean(axis=0) for px in player.values())
    radii = [np.sqrt(len(px) / np.pi) for px in player.values()]  # each pad's top seen as a disc of that radius
    assert np.linalg.norm(a - b) > 1.5 * sum(radii), (np.linalg.norm(a - b), radii)  # apart, with a gap between
    side = pad_pixels("side")
    assert min(len(px) for px in side.values()) < 0.5 * min(len(px) for px in player.values()), side_counts(side)
