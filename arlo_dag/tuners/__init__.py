"""Tuners: Optuna and DEAP genetic (see issue #3)."""
__all__ = []
