"""The Gymnasium adapters: the single env, the vector envs and their workers, the engine adapter and registration."""
