# The gather step of the blend comparisons (blend_subskill/gather.sh, blend_nodemo/gather.sh). Source it after
# setting S (the shared settings), O (the output folder), SUBS (the blend run folder whose sub-policies the shaped
# learners read) and MODES (the modes, space-separated). After the workers: one invocation per seed with every mode
# that seed finished (all reused, nothing trains) writes the seed's metrics.json and curves.csv over those modes
# (the report pairs the modes by seed).
. docs/results/drum/done_run.sh
for s in 0 1 2 3 4; do
  modes=""
  for m in $MODES; do done_run $O/seed$s/modes/$m && modes="$modes,$m"; done
  [ -z "$modes" ] && { echo "seed $s: no finished mode"; continue; }
  python train.py $S seed=$s "shaping.modes=[${modes#,}]" shaping.subpolicies=$SUBS hydra.run.dir=$O/seed$s \
    > $O/seed$s.gather.log 2>&1
  echo "seed $s [${modes#,}] rc=$?"
done
