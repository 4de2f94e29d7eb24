"""A Zenoh router as its own process:
``python tests/support/zenoh_router.py CONFIG.json5 ENDPOINT``.

No zenohd binary is on the registries we reach; a Python session opened in router mode is a
router. The config file is the one the compose demo gives the eclipse/zenoh image; only the
listen endpoint is replaced (loopback, an explicit test port).
"""

import json
import signal
import sys
import threading

import zenoh


def main() -> None:
    conf = zenoh.Config.from_file(sys.argv[1])
    conf.insert_json5("listen/endpoints", json.dumps([sys.argv[2]]))
    session = zenoh.open(conf)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print("router ready", flush=True)
    stop.wait()
    session.close()


if __name__ == "__main__":
    main()
