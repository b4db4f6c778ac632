"""`vsagen simulate --plant mujoco`: the generated controller against MuJoCo's link dynamics.

`scene` builds MuJoCo's model of the links (from the YAML tree or the URDF), `consistency` compares
its M(q) and bias with vsagen's before the loop, `plant` integrates the links (MuJoCo's forward
dynamics) together with the model's transmission, `animation` renders the arm moving.
"""

import os

# MuJoCo picks its OpenGL platform when it is imported: EGL renders offscreen without a display
os.environ.setdefault("MUJOCO_GL", "egl")
