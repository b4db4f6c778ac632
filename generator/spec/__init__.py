"""spec stage: reading and validating what users write (section 2.1-2.2 of DESIGN.md).

Takes model YAML files and URDFs (untrusted text: safe YAML, whitelisted expressions, the
free-text rule). Returns a frozen `ModelSpec` (`schema.load_spec`), a model YAML from a URDF
(`urdf_import.import_urdf`), seeded points in the declared ranges (`sampling`), the model's
`uncertainty` section and the plant of a robustness run with its parameter samples (`perturbation`).
May import: errors, version.
"""
