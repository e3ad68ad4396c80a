"""Package data: the shipped sweep files."""
