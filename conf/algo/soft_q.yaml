# Neural soft Q-learning (blend_rl SoftQLoss) on a discrete-action env, Boltzmann exploration.
defaults:
  - /schema/algo@_here_: soft_q
  - _self_

name: soft_q                 # algorithm label in metrics.json (and the loss module the loop builds)
alpha: 0.1                   # entropy temperature of the soft Bellman target alpha * logsumexp(Q / alpha)
explore_temperature: null    # Boltzmann temperature of the behaviour policy; null = alpha (MaxEnt-consistent)
gamma: 0.99                  # discount factor
frames: 100000               # env frames (steps) of the whole run: the x-axis of every curve
subpolicy_frames: null       # blend experiments: frames of each sub-policy (null = frames; reported, never counted)
subpolicy_demos: null        # blend experiments: each env.subrewards sub-policy imitates <this>_<name>.npz instead of
                             # demos (data/drum/planner_demos: planner_demos_snare.npz ...); null = demos for all
init_random_frames: 2000     # first frames drawn uniformly from the action space (no updates before them)
batch_size: 128              # transitions per gradient update
buffer_size: 100000          # replay capacity in transitions (allocated up to min(buffer_size, frames))
utd_ratio: 0.25              # update-to-data ratio: gradient updates per collected frame
tau: 0.01                    # target-network Polyak rate: target <- (1 - tau) target + tau online
hidden: [256, 256]           # hidden layer widths of the Q-net
activation: relu             # hidden activation: relu | tanh | elu
loss_function: l2            # TD regression loss: l2 | l1 | smooth_l1
lr: 1.0e-3                   # Adam learning rate of the Q-net
grad_clip: 10.0              # clip the gradient norm to this value (null = no clipping)
prioritized: false           # prioritized replay: unavailable here (TorchRL's C++ extension does not load)
eval_every: 5000             # frames between deterministic (greedy) evaluations on the separate eval env
eval_episodes: 10            # episodes per evaluation (mean return is logged)
log_every: 1000              # frames between train/ and time/ scalars (losses averaged over the interval)
demos: null                  # demonstration file replayed into a second buffer (drum kit: python -m blend_rl.drum.planner_demonstrations)
demo_limit: null             # use only the first N demonstrations of the file (quick runs, tests); null = all
demo_ratio: 0.25             # share of every batch drawn from the demonstrations (when demos is set)
pretrain_updates: 0          # updates on demonstrations before the first frame: critic loss + behaviour cloning (SAC)
pretrain_log_every: 1000     # pre-training updates between pretrain/ scalars (TensorBoard x-axis: updates)
bc_weight: 0.0               # online: + bc_weight * behaviour-cloning loss on the demonstration rows of every batch
