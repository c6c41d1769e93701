"""udviz."""
