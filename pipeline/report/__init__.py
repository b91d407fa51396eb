"""The paper report: its tables as data, filled from the evaluations, and its figures."""
