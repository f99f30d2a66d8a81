"""Training: the paper's network, A3C with curriculum learning, the Table I presets, evaluation.

Needs the ``train`` extra (torch, pymunk, numba, gymnasium).
"""
