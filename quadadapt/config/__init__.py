"""Configuration: the scenario schema, loading, and the one bridge from a scenario to the objects a flight is made of (build.py)."""
