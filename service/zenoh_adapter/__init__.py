"""The Zenoh adapter: the session's callbacks, and wire messages to typed commands and back."""
