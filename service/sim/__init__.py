"""The simulated arm that follows replanned paths, and the demo built on it."""
