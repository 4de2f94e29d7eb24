"""The configuration space: the joint grid, obstacles as the protocol gives them, and the
occupancy they cause."""
