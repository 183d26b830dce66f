# One worker of two: takes tasks in order, each at most once (../task_loop.sh). Every task is one composite
# learner without demonstrations; the shaped ones read the blend_subskill round's sub-policies from $SUBS
# (copy them first: README.md). <seed>:oracle shapes with the shipped policy's own soft value (not a blend).
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_nodemo/S.sh
TASKS=""
for s in 0 1 2 3 4; do for m in none value; do TASKS="$TASKS $s:$m"; done; done
for s in 0 1 2 3 4; do TASKS="$TASKS $s:oracle"; done
for s in 0 1 2 3 4; do TASKS="$TASKS $s:value_corrected"; done
for s in 0 1 2 3 4; do TASKS="$TASKS $s:q_init"; done
ready() { true; }
run_task() {  # seed, mode
  case $2 in
    none) python train.py $S seed=$1 "shaping.modes=[none]" hydra.run.dir=$O/seed$1 ;;
    oracle) python train.py $S seed=$1 experiment_name=neural "shaping.modes=[value]" \
              "shaping.subpolicies=[data/drum/policy]" hydra.run.dir=$ORACLE/seed$1 ;;
    *) python train.py $S seed=$1 "shaping.modes=[$2]" shaping.subpolicies=$SUBS hydra.run.dir=$O/seed$1 ;;
  esac > $O/seed$1.$2.log 2>&1
}
. docs/results/drum/task_loop.sh
