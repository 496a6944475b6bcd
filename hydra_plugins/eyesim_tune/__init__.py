"""eyesim's Hydra plugins: the tuning sweeper (eyesim/tune.py)."""
