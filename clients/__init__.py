"""What outside programs use: the protocol, the client library, the CLI and scenarios.

Importing this package must not import Taichi or PyBullet.
"""
