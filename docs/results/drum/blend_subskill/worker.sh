# One worker of two: takes tasks in order, each at most once (../task_loop.sh).
# sub:<pad> trains that pad's sub-policy in seed 0's folder, exactly as the blend run would (its own subskill
# demonstrations data/drum/subskill_<pad>.npz), so the two pads train side by side; <seed>:<mode> runs one composite
# learner and reuses seed 0's sub-policies. The zero-reward policy (value_corrected) imitates the two-pad
# demonstrations as before and the none learners do not read any sub-policy: both are the runs of
# docs/results/drum/blend (same commands), copied in by prepare.sh.
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_subskill/S.sh
TASKS="sub:snare sub:tom"
for m in value log_policy value_corrected q_sum; do for s in 0 1 2 3 4; do TASKS="$TASKS $s:$m"; done; done
subs_done() { done_run $O/seed0/subpolicies/snare && done_run $O/seed0/subpolicies/tom && done_run $O/seed0/subpolicies/zero; }
ready() { [ "${1%%:*}" = sub ] || subs_done; }  # composite learners wait for the sub-policies
run_task() {  # seed or "sub", mode or pad
  if [ "$1" = sub ]; then
    python train.py $S seed=0 experiment_name=neural env.subreward=$2 "shaping.modes=[none]" algo.frames=15000 \
      algo.demos=data/drum/subskill_$2.npz hydra.run.dir=$O/seed0/subpolicies/$2 > $O/sub.$2.log 2>&1
  else
    python train.py $S seed=$1 "shaping.modes=[$2]" shaping.subpolicies=$O/seed0 hydra.run.dir=$O/seed$1 > $O/seed$1.$2.log 2>&1
  fi
}
. docs/results/drum/task_loop.sh
