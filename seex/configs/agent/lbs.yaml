# @package _global_
# LBS (URLB-pixels variant): MLP 4×400 predicting the next step's KL(post ‖ prior) from (s_t, a_t);
# reward = predicted KL in imagination, normalised (momentum 0.95).
agent:
  name: lbs
  intrinsic:
    layers: 4
    units: 400
    normalize: true
    momentum: 0.95
