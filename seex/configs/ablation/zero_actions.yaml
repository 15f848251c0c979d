# @package _global_
# The zero-action control (beyond the paper): the world model never sees an action (both RSSMs,
# the inverse head and the exogeneity adversary read zeros) while the agent acts normally. A
# separation that the actions decide must fail under it. Combines with any other preset through
# the override: ablation=exclusive agent.world_model.zero_actions=true.
ablation_name: zero_actions
agent:
  world_model:
    zero_actions: true
