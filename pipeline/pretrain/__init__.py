"""Stage 1 around the model: which demos each pretraining variant sees, and its figures."""
