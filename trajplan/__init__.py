"""trajplan: optimal point-to-point trajectories for robot arms."""

__version__ = "0.1.0"
