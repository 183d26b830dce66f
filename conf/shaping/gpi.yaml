# Zero-shot generalised policy improvement (Barreto et al. 2017; max-ent: Hunt et al. 2019): act on max_i Q^{pi_i}_r,
# every sub-policy evaluated on the task reward (sum of its values on each sub-reward, entropy once).
# Tabular: exact evaluations (soft VI) or tables learned beside the sub-policies (soft Q). Neural: per sub-policy one
# critic per sub-reward and one for its entropy term, fitted off-policy on frames the sub-policies collect
# (blend_rl/neural/gpi.py); python train.py experiment=sac_gym env=pusher shaping=gpi shaping.subpolicies=[a,b]
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [gpi]                 # composition mode(s) to run; see blend_rl/shaping/potentials.py
subpolicies: null            # tabular: run folder with subpolicies.pt (null = train here); neural: list of run folders;
                             # neural blend experiments: another run of the experiment whose sub-policies to reuse
zero_reward: null            # neural value_corrected: run folder of a policy trained on the zero reward (same env)
where: env                   # neural: shape in the env (collector side) or on replay samples (replay)
n_samples: 4                 # neural SAC: candidate actions per sub-policy (plus its deterministic one) scored by
                             # max_i Q^{pi_i}_r, and next-state action samples in the critics' targets
# gpi_*: neural GPI only; a tabular run (experiment=taxi_blend) refuses them set away from these defaults
gpi_frames: 2000             # neural: task-env frames the sub-policies collect, in turn, for the critics (the
                             # mode's cost: metrics.json frames)
gpi_steps: 2000              # neural: Adam updates of each sub-policy's critics (soft policy evaluation)
gpi_batch_size: 256          # neural: transitions per update
gpi_hidden: [64, 64]         # neural: hidden widths of each critic (one MLP per sub-reward, one for the entropy term)
gpi_lr: 1.0e-3               # neural: Adam learning rate of the critics
gpi_tau: 0.01                # neural: target-network Polyak rate: target <- (1 - tau) target + tau online
