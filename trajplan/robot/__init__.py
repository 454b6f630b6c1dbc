"""The robot: its constant model, the URDF reader, the chain of bodies, inverse dynamics and collision geometry
(README §6)."""
