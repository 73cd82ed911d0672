"""Runnable pipeline definitions; ``default`` is what ``python -m arlo_dag run`` runs with no file."""
