"""Train: ``python train.py [experiment=NAME] [group=option ...] [key=value ...]`` (Hydra; ``--help`` lists groups).

A thin entry point: everything happens in :func:`blend_rl.run.run`.
"""

import sys


def _ctrl_c_outside_the_run() -> None:
    # Ctrl-C during start-up or after the run (inside it, blend_rl.run saves and exits 130 itself): nothing to save
    print("\nCtrl-C: stopped (outside the training itself: nothing was being trained)", file=sys.stderr)
    sys.exit(130)


try:
    import hydra
    from omegaconf import DictConfig

    from blend_rl.config import register_configs
    from blend_rl.run import BlendError, run

    register_configs()
except KeyboardInterrupt:
    _ctrl_c_outside_the_run()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> None:
    try:
        run(cfg)
    except BlendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        _ctrl_c_outside_the_run()
