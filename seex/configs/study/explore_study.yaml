# Claim 1 on toy_explore (docs/results.md): the coverage of SeeX's and Plan2Explore's
# pre-training without and with driving videos, five seeds each (grid cpu_study_explore).
# Resumable as every study: `seex study study=explore_study` continues where it stopped.
parts:
  - {name: explore_none, grid: cpu_study_explore, distractors: none, analyses: [coverage]}
  - {name: explore_driving, grid: cpu_study_explore, distractors: driving, analyses: [coverage]}
coverage_episodes: 20
