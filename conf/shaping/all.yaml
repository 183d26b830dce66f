# Every composition mode, learned side by side with the same seed (the taxi_blend comparison).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [none, value, value_corrected, log_policy, q_init, gpi_init, q_sum, max_q, gpi] # registry: blend_rl/shaping/modes.py
subpolicies: null            # tabular: run folder with subpolicies.pt (null = train here); neural: list of run folders;
                             # neural blend experiments: another run of the experiment whose sub-policies to reuse
zero_reward: null            # neural value_corrected: run folder of a policy trained on the zero reward (same env)
where: env                   # neural: shape in the env (collector side) or on replay samples (replay)
n_samples: 4                 # neural SAC: action samples per state in V(s) = E[Q - alpha log pi] (16: +32 % time)
prior_fade: null             # neural q_init / gpi_init: [start, end] online frames; the warm start's weight is 1 up
                             # to start, falls linearly to 0 at end (then the learner's own critic alone); null = keep
                             # it throughout
entropy_correction: false    # q_init / q_sum: prior sum_i Q_i - (n-1) Q_0 (each Q_i counts the entropy bonus; true = once)
weights: null                # value / value_corrected: one beta_i per sub-policy (env.subrewards order), Phi = sum_i
                             # beta_i V_i (value_corrected: - (sum_i beta_i - 1) V_0); null = all 1
scale_fade: null             # value / value_corrected: [start, end] steps (soft VI: iterations, neural: online
                             # frames); Phi is scaled by 1 up to start, linearly to 0 at end (the learner ends on the
                             # unshaped task); null = never
