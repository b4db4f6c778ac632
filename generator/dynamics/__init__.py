"""dynamics stage: the rigid-body core on CasADi SX (section 2.3 of DESIGN.md).

Takes a `ModelSpec`'s robot (a kinematic tree or explicit M(q), N(q, q̇)).
Returns RNEA, CRBA, ABA / LDLᵀ, Coriolis and their Taylor-mode time derivatives as SX expressions (`rigid_dynamics`).
May import: errors, version, spec.
"""
