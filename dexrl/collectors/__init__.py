"""Episode sampling on torchrl's Collector."""

from .episodes import EpisodeSampler, EpisodeStats, episode_stats, first_episode_mask

__all__ = ["EpisodeSampler", "EpisodeStats", "episode_stats", "first_episode_mask"]
