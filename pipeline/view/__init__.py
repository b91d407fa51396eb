"""Recordings and rollouts as Rerun recordings: what `touchwild view` logs (docs/view.md)."""
