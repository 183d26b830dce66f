# One worker of two for the Pusher warm-start round (README.md, "q_init"): takes tasks in order, each at most once
# (../drum/task_loop.sh). sub:<name> trains one sub-policy in seed 0's folder exactly as `python train.py $S seed=0`
# would (so that the two train side by side); <seed>:<mode> runs one composite learner, the q_init ones reusing
# seed 0's sub-policies.
cd "$(dirname "$0")/../../.." || exit 1
S="experiment=pusher_blend algo.frames=20000 algo.subpolicy_frames=30000 algo.init_random_frames=2000 algo.eval_every=1000 algo.eval_episodes=5 progress=false threads=1"
O=outputs/pusher_qinit
TASKS="sub:reach sub:push"
SEEDS=${SEEDS:-"0 1 2"}  # the first session ran seeds 0-2; the next SEEDS="3 4 5 6 7 8 9" (README.md)
for s in $SEEDS; do TASKS="$TASKS $s:none"; done
for s in $SEEDS; do TASKS="$TASKS $s:q_init"; done
. docs/results/drum/done_run.sh
ready() {
  case $1 in
    *:q_init) done_run $O/seed0/subpolicies/reach && done_run $O/seed0/subpolicies/push ;;
    *) true ;;
  esac
}
run_task() {
  if [ "$1" = sub ]; then
    python train.py $S seed=0 experiment_name=neural env.subreward=$2 "shaping.modes=[none]" algo.frames=30000 \
      hydra.run.dir=$O/seed0/subpolicies/$2 > $O/sub.$2.log 2>&1
  elif [ "$2" = none ]; then
    python train.py $S seed=$1 "shaping.modes=[none]" hydra.run.dir=$O/seed$1 > $O/seed$1.$2.log 2>&1
  else
    python train.py $S seed=$1 "shaping.modes=[$2]" shaping.subpolicies=$O/seed0 hydra.run.dir=$O/seed$1 > $O/seed$1.$2.log 2>&1
  fi
}
mkdir -p $O
. docs/results/drum/task_loop.sh
