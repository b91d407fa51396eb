"""touchwild: portable visuo-tactile gripper, recorder and pipeline (Touch in the Wild, NeurIPS 2025)."""
