"""Train: ``python train.py [experiment=NAME] [group=option ...] [key=value ...]`` (Hydra; ``--help`` lists groups).

A thin entry point: everything happens in :func:`blend_rl.run.run`.
"""

import sys

import hydra
from omegaconf import DictConfig

from blend_rl.config import register_configs
from blend_rl.objective import objective
from blend_rl.run import BlendError, run

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    try:
        return objective(run(cfg))  # what sweepers optimise (hydra/sweeper=optuna): the final evaluation return
    except BlendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
