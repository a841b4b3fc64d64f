"""Scripted baselines: the paper's controller as a policy, the paper's run, evaluation."""
