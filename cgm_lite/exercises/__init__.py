"""The checkers of the notebooks' exercises, one module per notebook (they recompute every answer)."""
