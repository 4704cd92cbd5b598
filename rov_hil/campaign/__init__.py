"""Campaigns: many flights diagnosed, many simulations swept, as tasks on a Dask cluster."""
