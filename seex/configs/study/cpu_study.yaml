# The paper's claims in miniature on a 2-core CPU (`seex study`, docs/results.md): toy_reach
# without and with video distractors (coverage, fine-tuning, Table 1, OOD, the learned mask
# and its strips). Distracted walker is `seex demo`'s (three seeds, docs/results.md) and the
# grid cpu_study_walker's (`seex sweep run grid=cpu_study_walker`): with the toy parts at the
# sizes where the mask forms it does not fit the study's 240 minutes on a 2-core CPU.
parts:
  - {name: toy_none, grid: cpu_study_toy, distractors: none, analyses: [coverage, separation, ood]}
  - {name: toy_driving, grid: cpu_study_toy, distractors: driving,
     analyses: [coverage, separation, uncertainty, ood]}
coverage_episodes: 20
separation_episodes: 2
uncertainty_states: 500
uncertainty_fit_updates: 500
ood_test: random
ood_episodes: 10
