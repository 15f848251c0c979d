# @package _global_
# APS (URLB-pixels variant): 5-d successor features φ (MLP feat → 1224 → 1224 → 5, unit norm),
# skills on the unit sphere resampled every 50 agent steps; r = particle entropy of φ (k = 12)
# + ⟨z, φ⟩. Fine-tuning fixes the least-squares task vector of reward on φ after the seed frames.
agent:
  name: aps
  intrinsic:
    layers: 2
    units: 1224
    skills: 5
    skill_every: 50
    knn_k: 12
    knn_rms: true
    knn_clip: 0.0001
    knn_memory_mb: 256
