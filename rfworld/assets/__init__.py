"""Package data: models and tables the simulator loads."""
