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


def tiny_graph(params: dict) -> dict:
    """`params` (a params.yaml mapping) with the pretraining of every variant made tiny, one variant,
    and splits that a handful of demos can fill."""
    pretrain = {
        **params["pretrain"],
        **TINY_PRETRAIN,
        "ood_environments": [],
        "split": {"val_fraction": 0.0, "test_fraction": 0.3, "seed": 42},
        "variants": {"full": {}},
    }
    return {**params, "pretrain": pretrain}
