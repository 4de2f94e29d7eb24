"""The planner core (pure, testable without transports) and its thin adapters.

Nothing heavy is imported here: importing ``neuroplan.service.obstacles`` must stay cheap, and
Taichi is only started by the modules that allocate fields.
"""
