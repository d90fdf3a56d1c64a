"""Reproductions of the paper's results: the default run, seeds, learning curves (paper §4.2), distillation
variants, evaluation of a saved run, the physics check."""
