"""The paper's tables as data: their rows, columns and published numbers (paper/touch_in_the_wild.tex).

Each table row names the evaluation (params.yaml `evaluate.runs`) whose simulated results fill it;
`PAPER` holds the real-robot success rates printed in the paper for the same cells (20 trials
each), `None` where the paper has no such row (this project's `tokens`).
"""

from __future__ import annotations

from dataclasses import dataclass

COLUMNS = {  # each task's columns, in the paper's order
    "test_tube_collection": ("Grasp", "Reorient", "Insert", "Whole Task"),
    "pencil_insertion": ("Reorient", "Insert", "Whole Task"),
    "fluid_transfer": ("Acquire", "Transfer", "Expel", "Whole Task"),
    "whiteboard_erasing": ("First Erase", "Second Erase", "Whole Task"),
}
TASK_TITLES = {
    "test_tube_collection": "Test Tube Collection",
    "pencil_insertion": "Pencil Insertion",
    "fluid_transfer": "Fluid Transfer",
    "whiteboard_erasing": "Whiteboard Erasing",
}
ENCODER_LABELS = {
    "vision_only": "Vision-Only",
    "without_cross_attention": "Ours w/o Cross-Attention",
    "without_pretraining": "Ours w/o Pretraining",
    "with_pretraining": "Ours w/ Pretraining",
    "tokens": "Token fusion, pretrained (this project)",
}
PAPER_ORDER = (
    "with_pretraining",
    "without_pretraining",
    "without_cross_attention",
    "vision_only",
)  # best first

_MAIN = {  # the comparison table (tab: real exp)
    "test_tube_collection": {
        "vision_only": (1.00, 0.25, 0.25, 0.25),
        "without_cross_attention": (1.00, 1.00, 0.50, 0.50),
        "without_pretraining": (1.00, 1.00, 0.70, 0.70),
        "with_pretraining": (1.00, 1.00, 0.85, 0.85),
    },
    "pencil_insertion": {
        "vision_only": (0.50, 0.65, 0.45),
        "without_cross_attention": (0.80, 0.75, 0.70),
        "without_pretraining": (0.80, 0.80, 0.75),
        "with_pretraining": (0.95, 0.90, 0.85),
    },
    "fluid_transfer": {
        "vision_only": (0.95, 0.85, 0.55, 0.55),
        "without_cross_attention": (0.90, 0.75, 0.75, 0.70),
        "without_pretraining": (1.00, 0.90, 0.80, 0.80),
        "with_pretraining": (1.00, 1.00, 0.90, 0.90),
    },
    "whiteboard_erasing": {
        "vision_only": (0.65, 0.65, 0.55),
        "without_cross_attention": (0.70, 0.50, 0.45),
        "without_pretraining": (0.60, 0.75, 0.60),
        "with_pretraining": (0.70, 0.75, 0.70),
    },
}


@dataclass(frozen=True)
class Row:
    label: str
    evaluations: dict[str, str]  # task -> evaluation name
    paper: dict[str, tuple[float, ...] | None]  # task -> the paper's values per column


@dataclass(frozen=True)
class TableSpec:
    key: str  # file stem
    title: str
    caption: str
    tasks: tuple[str, ...]
    rows: tuple[Row, ...]


def comparison() -> TableSpec:
    """The main table: four tasks x the four encoders of the paper, and `tokens`."""
    tasks = tuple(COLUMNS)
    rows = tuple(
        Row(label, {t: f"{t}-{encoder}" for t in tasks}, {t: _MAIN[t].get(encoder) for t in tasks})
        for encoder, label in ENCODER_LABELS.items()
    )
    return TableSpec(
        "comparison",
        "Comparison with baselines",
        "Success rate per stage (latched, as the paper scores them) and Whole Task.",
        tasks,
        rows,
    )


def heldout() -> TableSpec:
    """Held-out-task pretraining: the encoder pretrained with and without the task's demos."""
    tasks = ("test_tube_collection", "whiteboard_erasing")
    return TableSpec(
        "heldout",
        "Effect of removing task-specific demonstrations from pretraining",
        "The with-pretraining policy on the full pretraining corpus, and on the corpus without that "
        "task's demos.",
        tasks,
        (
            Row("With Pretraining (Ours)", {t: f"{t}-with_pretraining" for t in tasks},
                {"test_tube_collection": (1.00, 1.00, 0.85, 0.85), "whiteboard_erasing": (0.70, 0.75, 0.70)}),
            Row("Without Task Data in Pretraining", {t: f"{t}-heldout" for t in tasks},
                {"test_tube_collection": (1.00, 1.00, 0.80, 0.80), "whiteboard_erasing": (0.75, 0.75, 0.75)}),
        ),
    )  # fmt: skip


def new_sensors() -> TableSpec:
    """The test-tube policy with pads the world never used, beside the original pads."""
    task = "test_tube_collection"
    return TableSpec(
        "new_sensors",
        "Policy performance with new tactile sensors",
        "New sensors: pad ids no recording used (their own gain and baseline maps, drawn from the id).",
        (task,),
        (
            Row("Policy w/ Pretraining (Original Sensors)", {task: f"{task}-with_pretraining"},
                {task: (1.00, 1.00, 0.85, 0.85)}),
            Row("Policy w/ Pretraining (New Sensors)", {task: f"{task}-with_pretraining-new_sensors"},
                {task: (1.00, 1.00, 0.85, 0.85)}),
        ),
    )  # fmt: skip


TABLES = (comparison, heldout, new_sensors)
