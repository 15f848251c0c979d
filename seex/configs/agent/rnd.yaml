# @package _global_
# RND (URLB-pixels variant): predictor vs frozen random encoder+MLP to 512 on normalised pixels
# (clamped to ±5); label = error / running std, learned by the plug-in's reward head; no reward norm.
agent:
  name: rnd
  intrinsic:
    layers: 2
    units: 1024
    outputs: 512
    normalize: false
