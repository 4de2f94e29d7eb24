"""One load publisher: ``python tests/support/load_publisher.py ENDPOINT NAME SECONDS RATE``.

Writes sphere obstacles ``NAME-0`` .. ``NAME-9`` in turn at RATE puts per second for SECONDS,
then prints JSON: how many it sent, over how long, how long until the service's world showed its
last writes (it waits up to 60 s for that), and the last message of every id (what the
service's world must equal afterwards). Used by the load test and ``bench_load``.
"""

import json
import sys
import time

import zenoh


def main() -> None:
    endpoint, name, seconds, rate = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    s = zenoh.open(conf)
    time.sleep(0.5)
    last, sent, t0 = {}, 0, time.monotonic()
    while time.monotonic() - t0 < seconds:
        for _ in range(20):
            oid = f"{name}-{sent % 10}"
            msg = {
                "shape": "sphere",
                "center": [0.6 + 0.0001 * (sent % 997), -0.6, 1.3],
                "radius": 0.05,
            }
            # BLOCK: a state-defining write waits for room instead of being dropped when the
            # link is congested, so "the world equals the last writes" is about the service
            s.put(
                f"neuroplan/puma560/obstacles/{oid}",
                json.dumps(msg),
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            last[oid] = msg
            sent += 1
        behind = sent / rate - (time.monotonic() - t0)
        if behind > 0:
            time.sleep(behind)
    seconds = time.monotonic() - t0
    # Closing a session discards what it still queues, and a busy service reads slower than
    # this writes: stay until the service's world shows this publisher's last writes.
    done = time.monotonic()
    while time.monotonic() < done + 60 and not _applied(s, last):
        time.sleep(0.05)
    drained = time.monotonic() - done
    print(json.dumps({"sent": sent, "seconds": seconds, "drain_s": drained, "last": last}))
    s.close()


def _applied(session, last: dict) -> bool:
    for reply in session.get("neuroplan/puma560/world", timeout=2.0):
        if reply.ok is not None:
            world = json.loads(reply.ok.payload.to_bytes())["obstacles"]
            return all(k in world and world[k]["center"] == v["center"] for k, v in last.items())
    return False


if __name__ == "__main__":
    main()
