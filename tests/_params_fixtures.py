"""Params overrides that make the real graph tiny, for tests that run it end to end."""

TINY_PRETRAIN = {
    "model": {
        "encoder": {
            "vision": {
                "model_name": None,
                "pretrained": None,
                "image_size_px": 32,
                "quick_gelu": False,
                "dims": {"width": 32, "layers": 1, "heads": 2, "patch_size_px": 16},
            },
            "embed_dim": 32,
            "heads": 4,
        },
        "decoder_hidden": 32,
    },
    "train": {"epochs": 1, "checkpoint_every_steps": 2, "val_every_steps": 2, "log_every_steps": 1},
    "batch_size": 16,
    "loader_workers": 0,
    "device": "cpu",
    "figure_samples": 2,
}


TINY_POLICY = {
    "model": {
        "tactile_dim": 16,
        "obs_horizon": 2,
        "action_horizon": 8,
        "unet": {"down_dims": [16, 32], "kernel_size": 3, "groups": 8, "step_embed_dim": 16},
    },
    "train": {
        "epochs": 1,
        "warmup_steps": 1,
        "checkpoint_every_steps": 2,
        "val_every_steps": 2,
        "log_every_steps": 1,
    },
    "batch_size": 8,
    "loader_workers": 0,
    "device": "cpu",
    "anchor_every": 4,
    "split": {"val_fraction": 0.0, "seed": 42},
}

TINY_DOWNSTREAM = {  # one short test-tube demo (the expert played fast)
    "tasks": ["test_tube_collection"],
    "environments": ["lab"],
    "sessions_per_combination": 1,
    "demos_per_session": 1,
    "demo_duration_s": 4.0,
    "display_refresh_hz": [144.0],
    "preroll_s": 0.5,
    "gap_s_range": [0.5, 1.0],
    "postroll_s": 0.5,
}


TINY_EVALUATE = {"episodes": 1, "workers": 1, "env": {"environment": "lab", "max_duration_s": 2.0}}


def tiny_graph(params: dict) -> dict:
    """`params` (a params.yaml mapping) with the pretraining of every variant made tiny, one variant,
    splits that a handful of demos can fill, one short downstream demo, one tiny policy and one
    short evaluation of it."""
    pretrain = {
        **params["pretrain"],
        **TINY_PRETRAIN,
        "ood_environments": [],
        "split": {"val_fraction": 0.0, "test_fraction": 0.3, "seed": 42},
        "variants": {"full": {}},
    }
    downstream = {**params["sim_downstream"], **TINY_DOWNSTREAM}
    run = {"task": "test_tube_collection", "encoder": "with_pretraining", "pretrain": "full"}
    policy = {**params["policy"], **TINY_POLICY, "runs": {"test_tube_collection-with_pretraining": run}}
    evaluate = {
        **params["evaluate"],
        **TINY_EVALUATE,
        "runs": {"tube": {"policy": "test_tube_collection-with_pretraining"}},
    }
    dataset = {
        **params["dataset"],
        "image_size_px": TINY_PRETRAIN["model"]["encoder"]["vision"]["image_size_px"],
    }
    return {
        **params,
        "dataset": dataset,  # the images the tiny encoder takes (a policy refuses any other size)
        "pretrain": pretrain,
        "sim_downstream": downstream,
        "policy": policy,
        "evaluate": evaluate,
    }
