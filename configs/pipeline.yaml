# vagn pipeline configs/pipeline.yaml — what `make demo` runs (paths relative to this file).
out: ../runs/demo
config: jackal.yaml
course: courses/jackal_course.yaml
seed: 0
workers: 2
budget: null                       # tuning: evaluations per context (null: the config's, 1000)
epochs: null                       # training (null: the config's)
trials: 10                         # closed-loop trials per method
closed_loop: true                  # tune: refine each set in the demo's rebuilt world
full: false                        # true: also VAGN-V-eq1 and the single-frame predictors
                                   # (VAGN-V-single, VAGN-VG-single): pipeline_full.yaml
generalisation:                    # the same artifacts on the second course (its own table)
  course: courses/l_course.yaml
  trials: 10
