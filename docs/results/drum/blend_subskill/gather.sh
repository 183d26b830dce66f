# After the workers: every seed's metrics.json over the modes it finished (../gather_seeds.sh).
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_subskill/S.sh
SUBS=$O/seed0 MODES="none value value_corrected log_policy q_sum advantage q_init"
. docs/results/drum/gather_seeds.sh
