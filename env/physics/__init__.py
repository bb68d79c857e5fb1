"""The step math: the ego's dynamics, collision tests, coordinate frames, the road, and their compiled kernels."""
