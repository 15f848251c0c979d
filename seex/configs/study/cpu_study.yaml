# The paper's claims in miniature on a 2-core CPU (`seex study`, docs/results.md): toy_reach
# without and with video distractors (coverage, fine-tuning, Table 1, OOD) and distracted
# walker (scores, the learned mask and its strips).
parts:
  - {name: toy_none, grid: cpu_study_toy, distractors: none, analyses: [coverage, separation, ood]}
  - {name: toy_driving, grid: cpu_study_toy, distractors: driving,
     analyses: [coverage, separation, uncertainty, ood]}
  - {name: walker, grid: cpu_study_walker, analyses: [coverage, separation]}
coverage_episodes: 20
separation_episodes: 2
uncertainty_states: 500
uncertainty_fit_updates: 500
ood_test: random
ood_episodes: 10
