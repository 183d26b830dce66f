# One worker of two: takes tasks in order, each at most once (../task_loop.sh).
# sub:<name> trains one sub-policy in seed 0's folder exactly as `python train.py $S seed=0` would (snare and tom on
# their pad's reward terms, imitating data/drum/subskill_<pad>.npz; zero on the zero reward, imitating the two-pad
# demonstrations, for value_corrected), so that they train side by side; <seed>:<mode> runs one composite learner
# and reuses seed 0's sub-policies. Seed-major order: an interrupted comparison leaves whole seeds.
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_subskill/S.sh
TASKS="sub:snare sub:tom sub:zero"
for s in 0 1 2 3 4; do for m in none value log_policy value_corrected q_sum advantage q_init; do TASKS="$TASKS $s:$m"; done; done
pads_done() { done_run $O/seed0/subpolicies/snare && done_run $O/seed0/subpolicies/tom; }
ready() {  # composite learners wait for the sub-policies they read
  case $1 in
    sub:*|*:none) true ;;
    *:value_corrected) pads_done && done_run $O/seed0/subpolicies/zero ;;
    *) pads_done ;;
  esac
}
run_task() {  # seed or "sub", mode or sub-policy name
  if [ "$1" = sub ]; then
    demos=""; [ "$2" = zero ] || demos="algo.demos=data/drum/subskill_$2.npz"
    python train.py $S seed=0 experiment_name=neural env.subreward=$2 "shaping.modes=[none]" algo.frames=15000 \
      $demos hydra.run.dir=$O/seed0/subpolicies/$2 > $O/sub.$2.log 2>&1
  elif [ "$2" = none ]; then
    python train.py $S seed=$1 "shaping.modes=[none]" hydra.run.dir=$O/seed$1 > $O/seed$1.$2.log 2>&1
  else
    python train.py $S seed=$1 "shaping.modes=[$2]" shaping.subpolicies=$O/seed0 hydra.run.dir=$O/seed$1 > $O/seed$1.$2.log 2>&1
  fi
}
. docs/results/drum/task_loop.sh
