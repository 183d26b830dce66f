"""Evaluate: ``python evaluate.py [run=<run folder>] [score=<file.mid>] [episodes=N] [video=true] [out=<dir>]`` (Hydra).

Plays a score with a drumming run: a ``drum_trajopt`` run (its stored trajectory for the score it was made for,
else one re-optimised with the run's settings) or a learned policy (``experiment=drum_sac``; without ``run=`` the
policy shipped in ``data/drum/policy``), writing ``hits.csv``, ``eval.json``, ``timeline.png`` and with
``video=true`` ``performance.mp4``; or plays ``episodes`` of any other neural run's policy (Pusher, HalfCheetah,
Taxi one-hot: ``eval.json`` with the mean return, its std and 95 % CI, and the mp4). The files go into the
evaluation's own folder ``<run>/evaluate/<score|env>_<seed>/`` (or ``out``), never over the run's own files. A
thin entry point: everything happens in :func:`blend_rl.experiments.drum_trajopt.evaluate_run`.
"""

import os
import sys

# Headless rendering: MuJoCo picks its GL backend on first import, so choose EGL before anything imports it.
if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

try:  # a Ctrl-C while the imports load: one line, exit 130
    from blend_rl.cli import hold_ctrl_c

    hold_ctrl_c()  # from here a Ctrl-C waits for a safe point of the start-up (blend_rl.cli.hold_ctrl_c)
    import hydra
    from omegaconf import DictConfig

    from blend_rl.cli import entry_point, release_ctrl_c, task
    from blend_rl.schema import register_configs
    from blend_rl.validate import validate_evaluate_config

    register_configs()
except KeyboardInterrupt:
    print("\nCtrl-C: stopped (during start-up: nothing was evaluated)", file=sys.stderr)
    sys.exit(130)


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
@task  # BlendError and a full or read-only disk: one line, exit 2
def main(cfg: DictConfig) -> None:
    validate_evaluate_config(cfg)  # unknown keys (+foo=1) and ranges, before anything is loaded
    from blend_rl.experiments.drum_trajopt import evaluate_run

    release_ctrl_c()  # the start-up's imports are loaded: a Ctrl-C held during them stops here
    evaluate_run(cfg)


if __name__ == "__main__":
    # every file is written whole or not at all (blend_rl.run_folder.atomic_write)
    entry_point(
        main,
        config_name="evaluate",
        prog="evaluate.py",
        ctrl_c_message="the files written so far are whole, the one under way was not written",
    )
