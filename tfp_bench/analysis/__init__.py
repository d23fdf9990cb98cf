"""Mechanistic analyses of recorded memory traces: write-gain event alignment, the
same-observation hidden-state intervention, and their figures."""
