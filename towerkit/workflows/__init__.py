"""Orchestration across stages: evaluating a trained run on a dataset, and the paper benchmark
(`towerkit benchmark paper`: simulate, train, evaluate, baselines, bound, robustness, report)."""
