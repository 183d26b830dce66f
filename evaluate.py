"""Evaluate: ``python evaluate.py [run=<run folder>] score=<file.mid> [video=true] [out=<dir>]`` (Hydra).

Plays a score with a drumming run: a ``drum_trajopt`` run (its stored trajectory for the score it was made for,
else one re-optimised with the run's settings) or a learned policy (``experiment=drum_sac``; without ``run=`` the
policy shipped in ``data/drum/policy``), and writes ``hits.csv``, ``eval.json``, ``timeline.png`` and with
``video=true`` ``performance.mp4`` into the run folder (or ``out``). A thin entry point: everything happens in
:func:`blend_rl.experiments.drum_trajopt.evaluate_run` and :func:`blend_rl.drum.policy.evaluate_policy_run`.
"""

import os
import sys

# Headless rendering: MuJoCo picks its GL backend on first import, so choose EGL before anything imports it.
if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"



def _ctrl_c() -> None:
    # every file is written whole or not at all (blend_rl.run_folder.atomic_write)
    print("\nCtrl-C: stopped; the files written so far are whole, the one under way was not written",
          file=sys.stderr)
    sys.exit(130)


try:
    import hydra
    from omegaconf import DictConfig

    from blend_rl.config import register_configs
    from blend_rl.run import BlendError

    register_configs()
except KeyboardInterrupt:
    _ctrl_c()


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    from blend_rl.experiments.drum_trajopt import evaluate_run
    from blend_rl.run_folder import disk_error_line

    try:
        evaluate_run(cfg)
    except BlendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except OSError as exc:  # a full or read-only disk: one line naming the file (atomic writes left no half file)
        line = disk_error_line(exc)
        if line is None:
            raise
        print(f"error: {line}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        _ctrl_c()
