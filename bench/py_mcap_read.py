#!/usr/bin/env python3
"""Baseline for `rig bench --analysis-cycles N`: the official Python MCAP reader merely iterating and
decoding every message of a rig log (no analysis at all).

    python3 bench/py_mcap_read.py LOG.mcap [--topics /rig/state,...] [--max-seconds S]

Uses `mcap` + `mcap-protobuf-support` the documented way (docs/logging.md, "Reading from Python"):
make_reader(...).iter_decoded_messages(), which decodes each message into a protobuf object with the
descriptors stored in the file. Prints machine-readable lines:

    messages N          messages decoded (all topics asked for)
    state_messages M    of which /rig/state
    seconds S           wall time from opening the file to the last message
    messages_per_s X
    state_per_s Y       /rig/state messages (= control cycles) per second
    complete 1|0        0 when --max-seconds stopped it early (the rates are then over what it read)
"""

import argparse
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log")
    ap.add_argument("--topics", default="", help="comma-separated topics (default: every topic)")
    ap.add_argument("--max-seconds", type=float, default=0.0, help="stop after this long (0: read it all)")
    a = ap.parse_args()
    try:
        from mcap.reader import make_reader
        from mcap_protobuf.decoder import DecoderFactory
    except ImportError as e:
        print(f"py_mcap_read: {e}; install with python3 -m pip install mcap mcap-protobuf-support protobuf",
              file=sys.stderr)
        return 3
    topics = [t for t in a.topics.split(",") if t] or None
    n = states = 0
    complete = 1
    t0 = time.perf_counter()
    with open(a.log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, proto in reader.iter_decoded_messages(topics=topics):
            n += 1
            if channel.topic == "/rig/state":
                states += 1
            # Look at the clock every 64k messages only: the check itself must not cost.
            if a.max_seconds > 0 and (n & 0xFFFF) == 0 and time.perf_counter() - t0 > a.max_seconds:
                complete = 0
                break
    secs = time.perf_counter() - t0
    print(f"messages {n}")
    print(f"state_messages {states}")
    print(f"seconds {secs:.6f}")
    print(f"messages_per_s {n / secs:.1f}")
    print(f"state_per_s {states / secs:.1f}")
    print(f"complete {complete}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
