"""Dagster definitions folder (loaded by `dagster.components.load_from_defs_folder`); no logic here."""
