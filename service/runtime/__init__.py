"""The service runtime: typed commands, the core that decides, the inbox, the state store and
the server loop."""
