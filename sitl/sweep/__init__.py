"""Monte-Carlo sweeps of fleet runs on Dask (``python -m sitl.sweep``; see __main__).

grid: what runs (seeds x schemes x ``--set`` grids); task: one run on a worker; ports: each
running fleet's own port block on its host; metrics: a run's sweep.csv row; results:
sweep.csv and summary.json; plot: sweep.png; orphan_guard: a fleet dies with its worker.
"""
