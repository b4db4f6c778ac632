"""`vsagen robustness` (DESIGN 9.5): how a law fares on the plants the model only approximates.

The plants are the corners of the uncertainty box (`spec.perturbation.uncertainty_samples`), then
uniform draws in it; each runs the closed loop in C (`tools.closed_loop`) over the experiment. The
runs execute on Dask (`engine`), batch by batch; `job` prepares what a worker needs (the loop's C
source and the per-run inputs), `runs` is what a worker executes, `report` the statistics, table,
JSON and plots, `command` the command, `arguments` its options.
"""
