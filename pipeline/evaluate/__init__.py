"""Closed-loop evaluation of stage-2 policies in the simulated tasks: episodes over the cores, success
rates with Wilson intervals, rollout videos."""
