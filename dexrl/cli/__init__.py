"""Command-line entry points: each composes a Hydra config and hands it to plain Python."""
