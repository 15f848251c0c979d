# @package _global_
# APT (URLB-pixels variant): particle entropy of imagined deter states over the whole imagined
# batch (k = 12, mean of the k distances / running std, log(1 + d)), chunked kNN.
agent:
  name: apt
  intrinsic:
    knn_k: 12
    knn_rms: true
    knn_clip: 0.0
    knn_memory_mb: 256
