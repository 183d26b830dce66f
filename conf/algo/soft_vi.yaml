# Exact soft value iteration on the env's model (model-based; vectorised over states, modes and sub-policies).
defaults:
  - /schema/algo@_here_: soft_vi
  - _self_

name: soft_vi                # algorithm label in metrics.json
alpha: 0.1                   # entropy temperature: V = alpha * logsumexp(Q / alpha)
gamma: 0.99                  # discount factor (also used in the potential difference gamma*Phi(s') - Phi(s))
iterations: 60               # soft Bellman backups for each composite learner (x-axis of its learning curve)
subpolicy_tol: 1.0e-9        # sub-policies are iterated to convergence: stop when max |Q_k+1 - Q_k| < tol
max_iterations: 100000       # safety cap on sub-policy iterations (error if not converged by then)
