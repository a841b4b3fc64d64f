"""Training entry points (stable-baselines3)."""
