# Ablation "without the sequence": only L0, the input itself.
_target_: stages.simplify.NoSimplifier
