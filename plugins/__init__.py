"""slamcore's compute backends beside the reference, each a plugin of its own (one folder each)."""
