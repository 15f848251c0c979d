# @package _global_
# Open-loop separation (beyond the paper; seex/world_model/openloop.py, docs/separation.md), after
# Iso-Dream's isolation by prediction: from the posteriors at t-k both priors are rolled k = 3
# steps (endo with the batch's actions, exo without), o_t is reconstructed from their images
# mixed by the mask of the predicted features, and that mask pays lambda per pixel and channel so
# that the exo prediction is the default; the endo decoder keeps its own reconstruction.
ablation_name: openloop
agent:
  world_model:
    openloop_scale: 1.0
    openloop_mask_scale: 0.01
    endo_rec_scale: 0.1
