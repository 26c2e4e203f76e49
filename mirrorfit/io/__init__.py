"""File formats: the one place that knows how things are laid out on disk."""
