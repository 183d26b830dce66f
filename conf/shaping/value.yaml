# Potential-based shaping r + gamma*Phi(s') - Phi(s), Phi = sum_i V_i (thesis Eq. 4.5).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [value]               # composition mode(s) to run; see blend_rl/shaping/potentials.py
subpolicies: null            # tabular: run folder with subpolicies.pt (null = train here); neural: list of run folders;
                             # neural blend experiments: another run of the experiment whose sub-policies to reuse
zero_reward: null            # neural value_corrected: run folder of a policy trained on the zero reward (same env)
where: env                   # neural: shape in the env (collector side) or on replay samples (replay)
n_samples: 4                 # neural SAC: action samples per state in V(s) = E[Q - alpha log pi] (16: +32 % time)
weights: null                # value / value_corrected: one beta_i per sub-policy (env.subrewards order), Phi = sum_i
                             # beta_i V_i (value_corrected: - (sum_i beta_i - 1) V_0); null = all 1
scale_fade: null             # value / value_corrected: [start, end] steps (soft VI: iterations, neural: online
                             # frames); Phi is scaled by 1 up to start, linearly to 0 at end (the learner ends on the
                             # unshaped task); null = never
