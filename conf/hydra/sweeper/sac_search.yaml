# Optuna search over SAC's hyperparameters (hydra-optuna-sweeper, TPE sampler; needs the optuna extra):
#   python train.py -m experiment=sac_gym env=pusher hydra/sweeper=sac_search [hydra/launcher=joblib|ray_local|slurm]
# Each trial is one ordinary run (its own folder under hydra.sweep.dir); its objective is the run's final
# evaluation return (blend_rl/objective.py), maximised. The best trial lands in
# <hydra.sweep.dir>/optimization_results.yaml.
defaults:
  - optuna                   # the plugin's sweeper (its sampler group defaults to tpe)

sampler:
  seed: 0                    # TPE's own seed: the same study proposes the same trials (runs keep their seed= too)
  n_startup_trials: 10       # random trials before TPE starts modelling the good ones
direction: maximize          # the objective is a return: larger is better
study_name: sac_pusher       # label in optimization_results.yaml (and in the storage, when one is set)
storage: null                # null = in memory; e.g. sqlite:///optuna.db keeps the study across sweeps
n_trials: 30                 # trials of the whole study
n_jobs: 2                    # trials launched at once (the launcher runs them: basic one by one, joblib/ray in parallel)
max_failure_rate: 0.0        # share of failed trials (NaN objective, error) tolerated before the study stops
params:                      # Hydra sweep syntax; every key is a run config key
  algo.actor_lr: tag(log, interval(1e-4, 1e-3))   # actor Adam learning rate
  algo.critic_lr: tag(log, interval(1e-4, 1e-3))  # Q-nets' Adam learning rate
  algo.alpha: tag(log, interval(0.01, 0.5))       # fixed entropy temperature (learn_alpha=false, the default)
  algo.batch_size: choice(128, 256, 512)          # transitions per gradient update
  algo.tau: tag(log, interval(0.001, 0.02))       # target-network Polyak rate
  algo.utd_ratio: choice(0.5, 1.0, 2.0)           # gradient updates per collected frame
