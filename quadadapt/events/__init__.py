"""Mid-flight events that change the plant (none by default)."""
