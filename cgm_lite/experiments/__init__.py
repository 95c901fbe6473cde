"""Stage 5, experiments: the training loop (checkpoints, exact resume), the test-time loop and batched
evaluation (Algorithm 1), and the whole pipeline from a dataset to a scored agent."""
