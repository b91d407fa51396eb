# A learned pencil row on the demos that carry corrections (issue 27, part 2): cpu_learned.yaml's
# perception (the `cnn` tower from scratch with the pooled stem, random crop 0.9 and colour jitter,
# the pads through `without_cross_attention`'s tactile CNN) on cpu_oracle_demos.yaml's recording
# (120 pencil demos of the expert that misses on purpose, then aligns and descends slowly) and at
# the chosen pencil oracle's optimisation (40 epochs with the trailing stillness out past 0.5 s).
# Its recording is pencil's alone, so run it in a clone of its own (or the cpu_oracle_demos.yaml
# clone, whose recording it shares):
#   touchwild params show --params profiles/cpu_learned_pencil.yaml > params.new && mv params.new params.yaml
#   dvc repro evaluate@pencil_insertion-cnn-val   # validation seeds 2,000,100-149
#   dvc repro evaluate@pencil_insertion-cnn       # the cell: seeds 8,000,000-049, used for nothing else
# Measured 2026-12-24 (docs/evaluation.md "Learned rows"): 0/50 on 2,000,100-149 and 0/50 on 8,000,000-049
# (Reorient 10/50 and 7/50; the oracle on these demos reorients in 45): null.
extends: cpu_learned.yaml
sim_downstream:
  tasks: [pencil_insertion]
  sessions_per_combination: 24  # 120 demos, as cpu_oracle_demos.yaml
policy:
  runs:  # added to cpu_learned's runs
    pencil_insertion-cnn: {task: pencil_insertion, encoder: without_cross_attention, pretrain: architecture_only,
                           epochs: 40, trailing_still_s: 0.5}
evaluate:
  runs:  # added to cpu_learned's runs
    pencil_insertion-cnn-val: {policy: pencil_insertion-cnn, episodes: 50, seed_start: 2000100}
    pencil_insertion-cnn: {policy: pencil_insertion-cnn, episodes: 50, seed_start: 8000000}
