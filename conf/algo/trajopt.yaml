# Trajectory optimisation on the ProMP reward (thesis Eqs. 6.1-6.3) with torch autograd, then play + re-time.
# See blend_rl/drum/trajopt.py for the objective, the joint-target law and the timing compensation.
defaults:
  - /schema/algo@_here_: trajopt
  - _self_

name: trajopt                # algorithm label in metrics.json
iterations: 500              # optimiser steps for the whole score (L-BFGS stops earlier once it has stalled)
optimizer: lbfgs             # lbfgs (strong-Wolfe line search) or adam
lr: 1.0                      # step size: 1.0 for lbfgs; a few mrad (e.g. 0.003) for adam
history_size: 50             # L-BFGS curvature pairs kept
vaj_alpha: 1.0e9             # Eq. 6.2: r_vaj = -(|v|^2 + |a|^2 + |j|^2) / vaj_alpha per control step
windows: score               # score: one note's window scores the arm at a time; pad: Eq. 6.1 literally (sum over pads)
torque_weight: 1.0           # feasibility: penalty per (Nm over the limit)^2 of the planned joint torques; 0 = off
torque_scale: 0.8            # plan within this fraction of the actuator torque limits (the servos need headroom)
clearance_mm: 10.0           # feasibility: tip centre at least this high above a pad it passes over (outside strikes)
clearance_weight: 1.0        # penalty per (mm below the clearance)^2; 0 = off
strike_depth_mm: 3.0         # at each planned onset the planned tip is this far below the contact height (hits robustly)
strike_weight: 10.0          # penalty per (mm above strike depth)^2 at an onset; 0 = off
strike_zone_s: 0.02          # +- around a planned onset where the pad, not the motors, stops the stick [s]
init: promp                  # start from the chosen ProMP's mean per note (promp) or the ready posture (ready)
feedforward: inverse_dynamics  # joint targets: inverse_dynamics (torque-limited), servo (gravity + velocity), none
calibrate: true              # play each (pad, ProMP) alone first: its contact delay and hit velocity
calibration_iterations: 60   # optimiser steps for each calibration stroke
timing_iterations: 5         # re-timing rounds at most (play, measure each note's error, shift its part of the plan)
timing_tol_ms: 1.0           # stop re-timing once every note is hit within this [ms] (the detector's step is 1 ms)
timing_window_s: 0.1         # a note's error is measured from the nearest hit on its pad within this [s]
follow_velocity: true        # in the same rounds, scale each note's stroke until its hit velocity matches the note's
velocity_tol: 5.0            # ... and stop only once every note is also within this many MIDI velocity units
velocity_gain_range: [0.3, 2.0]  # stroke gains allowed (1 = the ProMP style as planned; speed ~ proportional to it)
linearise_every: 50          # refresh the torque model (inertia, bias forces along the plan) every this many steps
log_every: 1                 # TensorBoard train/* scalars every this many optimiser steps
