# @package _global_
# Exclusive separation (beyond the paper; seex/world_model/exclusive.py, docs/separation.md): the
# mask is trained towards the pixels where the endo prior's images under the batch's actions and
# under other actions differ (gated on the prior using the actions), the endo decoder keeps its
# own reconstruction, s- is kept free of the actions by an adversary, and s+ gets no free nats.
ablation_name: exclusive
agent:
  world_model:
    mask_action_scale: 0.1
    endo_rec_scale: 0.1
    exo_adversary_scale: 1.0
    endo_kl_free: 0.0
