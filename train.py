"""Train: ``python train.py [experiment=NAME] [group=option ...] [key=value ...]`` (Hydra; ``--help`` lists groups
and documents every key of the selected config).

A thin entry point: the config is composed and validated (:mod:`blend_rl.validate`, before Hydra creates the run
folder) and everything else happens in :func:`blend_rl.run.run`, imported only then, so that ``--help`` and a
rejected override answer without loading torch.
"""

import sys

try:  # a Ctrl-C while the imports load: one line, exit 130
    from blend_rl.cli import hold_ctrl_c

    hold_ctrl_c()  # from here a Ctrl-C waits for a safe point of the start-up (blend_rl.cli.hold_ctrl_c)
    import hydra
    from omegaconf import DictConfig

    from blend_rl.cli import entry_point, task
    from blend_rl.schema import register_configs

    register_configs()
except KeyboardInterrupt:
    print("\nCtrl-C: stopped (during start-up: nothing was being trained)", file=sys.stderr)
    sys.exit(130)


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
@task
def main(cfg: DictConfig) -> float:
    from blend_rl.objective import objective
    from blend_rl.run import run

    return objective(run(cfg))  # what sweepers optimise (hydra/sweeper=optuna): the final evaluation return


if __name__ == "__main__":
    entry_point(
        main,
        config_name="config",
        prog="train.py",
        ctrl_c_message="outside the training itself: nothing was being trained",
    )
