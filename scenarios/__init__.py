"""Package data: the shipped scenarios (``quadadapt scenarios`` lists them)."""
