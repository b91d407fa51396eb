"""Stage 2's recipe: what one policy run trains on and with (`pipeline.stages.policy` runs it)."""
