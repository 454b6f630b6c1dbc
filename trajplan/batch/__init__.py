"""Batches of tasks: jobs, their schedule, the workers (processes or a Dask cluster) and the summary."""
