# The test-tube row of the CPU ablation's main table (profiles/cpu_ablation.yaml), about 40 min on 2 cores:
#   touchwild params show --params profiles/cpu_ablation_test_tube.yaml > params.new && mv params.new params.yaml
#   dvc repro evaluate@test_tube_collection-vision_only evaluate@test_tube_collection-without_cross_attention \
#             evaluate@test_tube_collection-without_pretraining evaluate@test_tube_collection-with_pretraining
# Only the test tube's downstream demos are recorded (10, in the lab); the rest is the CPU ablation
# profile. The pretraining corpus then lacks the other tasks' downstream demos, so these cells are
# close to, not the same as, that profile's full run.
# Measured (2026-12-17, after the lead-in fix): without_cross_attention 0/20 in every column, loss
# 0.17 after its 750 steps: undertrained (docs/evaluation.md "What the CPU runs show").
extends: cpu_ablation.yaml
sim_downstream:
  tasks: [test_tube_collection]
