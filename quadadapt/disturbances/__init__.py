"""Disturbances on the plant: wind through the drag law (none by default)."""
