"""The sensor stage between plant and controller (identity by default): what the controller and estimators see instead of the true state."""
