"""Path generation and speed profiles: ``optimize(timeline) -> Motions``."""
