"""Campaigns: sweeps (locally or on Dask) and the speed benchmark."""
