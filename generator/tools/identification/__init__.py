"""Parameter identification (`vsagen identify`): least squares of the link equation over a log.

Modules: `regressor` (the equations A π = b of a model, and its own base parameters), `base` (the
identifiable combinations of a stacked regressor), `data` (the log and its zero-phase derivatives),
`estimate` (weighted least squares), `command` (the command line).
"""
