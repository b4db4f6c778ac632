"""linearize stage: the family-independent feedback-linearization engine (section 2.5 of DESIGN.md).

Takes a control-affine system ẋ = f(x) + G(x)u with output blocks, as SX.
Returns relative degrees, the drift α, the decoupling matrix Q, Ψ and the linearizability report (`engine.linearize`).
May import: errors, version.
"""
