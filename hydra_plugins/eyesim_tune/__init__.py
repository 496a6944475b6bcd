"""eyesim's Hydra plugins: the tuning sweeper (agents/tune.py)."""
