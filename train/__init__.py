"""PPO training with state-dropout curricula, the TTC baseline, evaluation and plots."""
