"""Reward-learning methods, one module each: airl, phirl (and the baselines as they land)."""
