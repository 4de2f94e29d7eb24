"""The planner library: settings, the planner with its warm start, paths, results, errors.

No transport and no viewer: it loads neither Zenoh nor Rerun nor PyBullet.
"""
