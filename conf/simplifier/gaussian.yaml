# Gaussian blur, kernel sizes at 512 px for L1..L4 (paper's ablation).
_target_: stages.simplify.GaussianSimplifier
kernel_sizes: [2, 6, 10, 14]
