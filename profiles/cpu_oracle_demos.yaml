# The demos lever on the pencil oracle (issue 27, "enough demos"): cpu_oracle.yaml's `state` row on
# 120 demos of pencil insertion in place of 30, at the same optimisation (~8,100 steps of batch 64:
# 100 epochs of 27 training demos there, 25 epochs of 117 here; 50 of 54 for the middle point).
# Its recording is pencil's alone, so run it in a clone of its own: in a tree holding
# cpu_oracle.yaml's recording, sim-record-downstream would remove the other tasks' sessions (they are
# no longer planned). In that clone:
#   touchwild params show --params profiles/cpu_oracle_demos.yaml > params.new && mv params.new params.yaml
#   dvc repro evaluate@pencil_insertion-state-d120-val evaluate@pencil_insertion-state-d60-val  # the lever
#   dvc repro evaluate@pencil_insertion-state-d120                                             # the cell
# Sessions 00-05 are cpu_oracle.yaml's (same session ids, so the same seeds and demos); 06-23 are new.
# Seeds: the lever on validation seeds 2,000,100-119 (cpu_oracle's 30-demo row there: 7/20), the cell
# on 6,000,000 on, used for nothing else. Measured 2026-12-24: docs/evaluation.md "The oracle".
# The chosen pencil oracle (docs/evaluation.md "Where the rod must go"): -still on the recording of the
# expert that misses on purpose, its state with the goal offset (both on main since 2026-12-24's sixth
# session, so this profile records them): 43/50 [0.74, 0.93] on 2,000,100-149, 42/50 [0.71, 0.92] on
# 6,000,000-049, 8,880 steps, ~53 min with two threads alone. The rows above it were measured with the
# expert and state of their day (the sections they name): rerun today they train on the new demos.
#   dvc repro evaluate@pencil_insertion-state-d120-still-final
extends: cpu_oracle.yaml
sim_downstream:
  tasks: [pencil_insertion]
  sessions_per_combination: 24  # 120 demos
policy:
  runs:  # added to cpu_oracle's runs
    pencil_insertion-state-d120: {task: pencil_insertion, encoder: state, pretrain: architecture_only, epochs: 25}
    pencil_insertion-state-d60: {task: pencil_insertion, encoder: state, pretrain: architecture_only, demos: 54,
                                 epochs: 50}
    # the next lever: the demos' trailing stillness left out past 0.5 s (39 % of the windows; 40 epochs keep the steps)
    pencil_insertion-state-d120-still: {task: pencil_insertion, encoder: state, pretrain: architecture_only, epochs: 40,
                                        trailing_still_s: 0.5}
    # the action ranges per chunk step (docs/evaluation.md "Inputs past their training range"): against -still
    pencil_insertion-state-d120-still-ps: {task: pencil_insertion, encoder: state, pretrain: architecture_only,
                                           epochs: 40, trailing_still_s: 0.5, model: {action_norm: per_step}}
    # no observation history (a policy that copies its last speed stalls where it slowed): 33/50 against
    # -still's 29/50 on 2,000,100-149 (+13 / -9), not separated; obs_horizon stays 2
    pencil_insertion-state-d120-still-oh1: {task: pencil_insertion, encoder: state, pretrain: architecture_only,
                                            epochs: 40, trailing_still_s: 0.5, model: {obs_horizon: 1}}
evaluate:
  runs:  # added to cpu_oracle's runs
    pencil_insertion-state-d120-val: {policy: pencil_insertion-state-d120, episodes: 20, seed_start: 2000100}
    pencil_insertion-state-d60-val: {policy: pencil_insertion-state-d60, episodes: 20, seed_start: 2000100}
    pencil_insertion-state-d120-still-val: {policy: pencil_insertion-state-d120-still, episodes: 20, seed_start: 2000100}
    # 30 more validation seeds for the stillness lever (2,000,120-149: with the 20 above, N 50 each)
    pencil_insertion-state-d120-val2: {policy: pencil_insertion-state-d120, episodes: 30, seed_start: 2000120}
    pencil_insertion-state-d120-still-val2: {policy: pencil_insertion-state-d120-still, episodes: 30, seed_start: 2000120}
    pencil_insertion-state-d120-still-ps-val: {policy: pencil_insertion-state-d120-still-ps, episodes: 50,
                                               seed_start: 2000100}
    pencil_insertion-state-d120-still-oh1-val: {policy: pencil_insertion-state-d120-still-oh1, episodes: 50,
                                                seed_start: 2000100}
    pencil_insertion-state-d120: {policy: pencil_insertion-state-d120, seed_start: 6000000}
    pencil_insertion-state-d120-still-final: {policy: pencil_insertion-state-d120-still, episodes: 50,
                                              seed_start: 6000000}
