"""The task: observation, reward, termination, curricula, the batched core, its config and action checks."""
