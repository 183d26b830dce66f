# Baseline: learn on the env reward, warm-started from Q = sum_i Q_i.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [q_init]              # composition mode(s) to run; see blend_rl/shaping/potentials.py
subpolicies: null            # tabular: run folder with subpolicies.pt (null = train here); neural: list of run folders;
                             # neural blend experiments: another run of the experiment whose sub-policies to reuse
zero_reward: null            # neural value_corrected: run folder of a policy trained on the zero reward (same env)
where: env                   # neural: shape in the env (collector side) or on replay samples (replay)
n_samples: 4                 # neural SAC: action samples per state in V(s) = E[Q - alpha log pi] (16: +32 % time)
prior_fade: null             # neural q_init: [start, end] online frames; the warm start's weight is 1 up to start, falls
                             # linearly to 0 at end (then the learner's own critic alone); null = keep it throughout
entropy_correction: false    # q_init: prior sum_i Q_i - (n-1) Q_0 (each Q_i counts the entropy bonus; true = once);
                             # neural runs take Q_0 from shaping.zero_reward
