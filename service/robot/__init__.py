"""The robot model: URDF, collision geometry, the sphere covering and the planned chain."""
