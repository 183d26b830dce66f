# Copies the runs this comparison shares with docs/results/drum/blend (run that one first): the zero-reward
# sub-policy and the five none learners (identical commands; neither reads the per-pad sub-policies).
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_subskill/S.sh
P=outputs/drum_blend5
mkdir -p $O/seed0/subpolicies && cp -r $P/seed0/subpolicies/zero $O/seed0/subpolicies/
for s in 0 1 2 3 4; do mkdir -p $O/seed$s/modes && cp -r $P/seed$s/modes/none $O/seed$s/modes/; done
