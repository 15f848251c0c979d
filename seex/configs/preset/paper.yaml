# @package _global_
# paper: URLB-pixels sizes and SeeX Table 2 — the dataclass defaults (seex/agent/config.py).
agent: {}
train: {}
preset_name: paper
