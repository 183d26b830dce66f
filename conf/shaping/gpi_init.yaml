# Baseline: learn on the env reward, warm-started from Q = max_i Q^{pi_i}_r (the GPI task values: every sub-policy
# evaluated on the task reward, as shaping=gpi does). Tabular: the table starts at the exact / learned evaluations.
# Neural: the successor critics are fitted first (the gpi_* keys; their frames are the mode's cost, metrics.json
# gpi_init), then the learner's critic is a residual over them as in q_init (blend_rl/neural/gpi.py make_gpi_prior).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [gpi_init]            # composition mode(s) to run; see blend_rl/shaping/modes.py
subpolicies: null            # tabular: run folder with subpolicies.pt (null = train here); neural: list of run folders;
                             # neural blend experiments: another run of the experiment whose sub-policies to reuse
zero_reward: null            # neural value_corrected: run folder of a policy trained on the zero reward (same env)
where: env                   # neural: shape in the env (collector side) or on replay samples (replay)
n_samples: 4                 # neural SAC: next-state action samples in the successor critics' targets
prior_fade: null             # neural: [start, end] online frames; the warm start's weight is 1 up to start, falls
                             # linearly to 0 at end (then the learner's own critic alone); null = keep it throughout
# gpi_*: neural only (the successor critics); a tabular run refuses them set away from these defaults
gpi_frames: 2000             # neural: task-env frames the sub-policies collect, in turn, for the critics (the
                             # mode's cost: metrics.json gpi_init.frames, not counted in the learner's frames)
gpi_steps: 2000              # neural: Adam updates of each sub-policy's critics (soft policy evaluation)
gpi_batch_size: 256          # neural: transitions per update
gpi_hidden: [64, 64]         # neural: hidden widths of each critic (one MLP per sub-reward, one for the entropy term)
gpi_lr: 1.0e-3               # neural: Adam learning rate of the critics
gpi_tau: 0.01                # neural: target-network Polyak rate: target <- (1 - tau) target + tau online
