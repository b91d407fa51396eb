# Learned rows on the CPU (issue 27, part 2): the oracle's demos, windows, U-Net and optimisation
# (profiles/cpu_oracle.yaml: 30 demos a task, 100 epochs at batch 64), with perception that learns
# from scratch in place of the privileged state: the `cnn` tower (GroupNorm, spatial softmax;
# docs/models.md "Vision towers") with ResNet's pooled stem (96 px -> a 6x6 map, 0.6 s a training
# step with one thread against 1.1 s without the pool), random crop 0.9 and colour jitter in
# training (docs/policy.md), and the pads through `without_cross_attention`'s tactile CNN, which
# reads the fluid's bulb (tactile R^2 0.93 against the pixels' 0.03, docs/sim_tasks.md).
# In a clean clone (the recording is cpu_oracle's, so a tree that ran it reuses its dataset):
#   touchwild params show --params profiles/cpu_learned.yaml > params.new && mv params.new params.yaml
#   dvc repro evaluate@fluid_transfer-cnn evaluate@test_tube_collection-cnn
# Seeds: no setting of these rows was chosen on any evaluation seeds (the epochs are the oracle's,
# chosen on 2,000,100-119; tower and augmentation are Diffusion Policy's and UMI's); the cells are
# seeds 5,000,000 on, used for nothing else. Measured 2026-12-24 (docs/evaluation.md "Learned rows"), two
# trainings side by side with one torch thread each: 115-122 min a policy (~1.1 steps/s); fluid Whole Task
# 3/50 [0.02, 0.16], test tube 0/50.
extends: cpu_oracle.yaml
pretrain:
  model:
    encoder:  # every row's tower (stage 1's); the oracle reads no image, so its cells stay as measured
      vision: {kind: cnn, model_name: null, pretrained: null, dims: null, image_size_px: 96, quick_gelu: false,
               cnn: {channels: [16, 32, 64], blocks: 1, channels_per_group: 16, keypoints: 32, width: 128,
                     stem_pool: true}}
policy:
  model:
    augment: {crop_fraction: 0.9, color_jitter: true}
  runs:  # added to params.yaml's and cpu_oracle's runs
    fluid_transfer-cnn: {task: fluid_transfer, encoder: without_cross_attention, pretrain: architecture_only}
    test_tube_collection-cnn: {task: test_tube_collection, encoder: without_cross_attention, pretrain: architecture_only}
evaluate:
  runs:
    fluid_transfer-cnn: {policy: fluid_transfer-cnn, seed_start: 5000000}
    test_tube_collection-cnn: {policy: test_tube_collection-cnn, seed_start: 5000000}
