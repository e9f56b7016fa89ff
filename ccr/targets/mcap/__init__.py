"""mcap."""
