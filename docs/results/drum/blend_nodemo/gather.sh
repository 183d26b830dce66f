# After the workers: every seed's metrics.json over the modes it finished (../gather_seeds.sh; $SUBS: S.sh).
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_nodemo/S.sh
MODES="none value value_corrected q_init"
. docs/results/drum/gather_seeds.sh
