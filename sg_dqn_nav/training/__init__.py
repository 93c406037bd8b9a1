"""Training and choosing models: ``config`` (``TrainConfig``, torch-free), ``train`` (Algorithm 1 for S seeds, one
loop for every learned method), ``selection`` (re-validating checkpoints) and ``sweep`` (grids of runs on Dask)."""
