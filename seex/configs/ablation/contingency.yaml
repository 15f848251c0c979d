# @package _global_
# Contingency separation (beyond the paper; seex/world_model/contingency.py, docs/separation.md):
# a small conv head g learns, at every pixel, a Gaussian over the action from [o_t, o_t - o_t-1];
# the mask is trained towards 1 where g's action information exceeds tau_c on the pixels that
# changed, towards 0 on the other changed pixels; the endo decoder keeps its own reconstruction.
# The pointwise score (the action taken) rather than the expected one: only it tells the agent
# from a look-alike (docs/separation.md, measured).
ablation_name: contingency
agent:
  world_model:
    contingency_scale: 1.0
    contingency_mask_scale: 1.0
    contingency_score: pointwise
    endo_rec_scale: 0.1
