# vagn pipeline configs/pipeline_full.yaml — the opt-in full evaluation: every row of
# configs/pipeline.yaml, and the single-frame predictors and VAGN-V-eq1 beside them.
out: ../runs/demo-full
config: jackal.yaml
course: courses/jackal_course.yaml
seed: 0
workers: 2
budget: null                       # tuning: evaluations per context (null: the config's, 1000)
epochs: null                       # training (null: the config's)
trials: 10                         # closed-loop trials per method
closed_loop: true                  # tune: refine each set in the demo's rebuilt world
full: true                         # VAGN-V-eq1, and the single-frame predictors beside the
                                   # memory ones (VAGN-V-single, VAGN-VG-single)
generalisation:                    # the same artifacts on the second course (its own table)
  course: courses/l_course.yaml
  trials: 10
