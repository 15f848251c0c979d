# @package _global_
# ICM (URLB-pixels variant): forward-model error on stop-gradient encoder embeddings, labelled on
# replay and learned by the plug-in's reward head; reward normalised (momentum 0.95).
agent:
  name: icm
  intrinsic:
    layers: 1
    units: 1536
    normalize: true
    momentum: 0.95
