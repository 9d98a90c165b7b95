#!/usr/bin/env python3
"""Check a rig MCAP log with the official Python reader.

usage: check_mcap.py FILE [--expect-truncated]

Decodes every message of /rig/state, /rig/timing, /rig/events and /rig/params with mcap and
mcap-protobuf-support (pip install mcap mcap-protobuf-support protobuf) and checks:

- one /rig/state and one /rig/timing per cycle, sequence = cycle (mod 2^32), contiguous except for
  deadlines skipped after overruns (the running `missed` count of /rig/timing) and the drops and
  write-error losses the log itself reports in /rig/events;
- every field of every message decodes (enums have known values, floats are finite except a missing
  force, signs are +-1, the estimated states are present);
- log_time = publish_time = the sample time, increasing on every channel;
- the "config" metadata record is there;
- the file is complete (summary and footer), or, with --expect-truncated, that it is not and the
  complete chunks still read (the linear reader is the way to read a file without its summary).

Prints one summary line; exits 1 on any failure, 2 on usage errors.
"""

import argparse
import math
import re
import sys

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Metadata
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

TOPICS = ("/rig/state", "/rig/timing", "/rig/events", "/rig/params")
SCHEMAS = {
    "/rig/state": "rig.State",
    "/rig/timing": "rig.Timing",
    "/rig/events": "foxglove.Log",
    "/rig/params": "rig.Params",
}
LAWS = {"passive": 0, "rakheja-sankar": 1, "nrs": 2, "skyhook": 3, "groundhook": 4, "lrd": 5, "fuzzy": 6}
CONFIG_KEYS = ("config_toml", "period_ns", "backend", "version", "started_unix_ns")
DROPPED = re.compile(r"^dropped (\d+) records \(channel full\)$")
LOST = re.compile(r"^log write error: lost (\d+) messages")
MAX_REPORTED = 20


class Checker:
    def __init__(self):
        self.failures = []

    def fail(self, text):
        self.failures.append(text)

    def check(self, ok, text):
        if not ok:
            self.fail(text)
        return ok


def check_fields(c, msg, where):
    """Every field of a decoded protobuf message is readable and of a sane value."""
    for field in msg.DESCRIPTOR.fields:
        value = getattr(msg, field.name)
        if field.enum_type is not None:
            c.check(
                value in field.enum_type.values_by_number,
                f"{where}: {field.name} = {value} is not a {field.enum_type.name}",
            )
        elif field.message_type is not None and field.message_type.full_name != "google.protobuf.Timestamp":
            if c.check(msg.HasField(field.name), f"{where}: {field.name} missing"):
                check_fields(c, value, f"{where}.{field.name}")
        elif isinstance(value, float):
            finite = math.isfinite(value)
            if field.name == "force" and not finite:
                # No force sensor: NaN, with status MISSING.
                c.check(math.isnan(value) and msg.force_status == 3, f"{where}: force {value} but not missing")
            else:
                c.check(finite, f"{where}: {field.name} = {value}")
        elif field.name in ("sx", "sv", "s_vmass", "s_vbase"):
            c.check(value in (-1, 1), f"{where}: sign {field.name} = {value}")


def read_messages(path, c):
    """(messages, truncated, summary_present): every decoded message on the rig topics, in file order
    for a truncated file and in log-time order (the official indexed path) for a complete one."""
    messages = []
    with open(path, "rb") as f:
        try:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
        except Exception as e:  # no footer: the indexed reader cannot start
            summary, why = None, f"{type(e).__name__}: {e}"
        else:
            why = None
        if summary is not None:
            for schema, channel, message, proto in reader.iter_decoded_messages(topics=list(TOPICS)):
                messages.append((schema, channel, message, proto))
            return messages, False, True
    # Without a summary: the linear reader, in file order (log_time_order=True would sort the whole
    # file first and so yield nothing before the end-of-file error of a truncated file).
    truncated = False
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            for item in reader.iter_decoded_messages(topics=list(TOPICS), log_time_order=False):
                messages.append(item)
        except (McapError, EOFError, ValueError) as e:
            truncated = True
            why = why or f"{type(e).__name__}: {e}"
        except Exception as e:  # the reader's EndOfFile and friends
            truncated = True
            why = why or f"{type(e).__name__}: {e}"
    if not truncated:
        c.fail(f"no summary ({why}) but the linear read ended cleanly")
    return messages, True, False


def read_metadata(path):
    """Metadata records (name -> dict), read linearly so that a truncated file works too."""
    found = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Metadata):
                    found.setdefault(record.name, dict(record.metadata))
        except Exception:
            pass
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file")
    ap.add_argument("--expect-truncated", action="store_true", help="the file must lack its summary")
    args = ap.parse_args()
    c = Checker()
    try:
        messages, truncated, has_summary = read_messages(args.file, c)
    except Exception as e:
        print(f"check_mcap: {args.file}: cannot read: {type(e).__name__}: {e}", file=sys.stderr)
        return 1

    if args.expect_truncated:
        c.check(truncated, "expected a truncated file, but it is complete")
    else:
        c.check(not truncated, "the file is truncated (no summary); pass --expect-truncated if that is expected")

    by_topic = {t: [] for t in TOPICS}
    for schema, channel, message, proto in messages:
        c.check(channel.message_encoding == "protobuf", f"{channel.topic}: encoding {channel.message_encoding}")
        c.check(schema is not None and schema.encoding == "protobuf", f"{channel.topic}: schema encoding")
        c.check(schema.name == SCHEMAS[channel.topic], f"{channel.topic}: schema {schema.name}")
        by_topic[channel.topic].append((message, proto))

    states, timings = by_topic["/rig/state"], by_topic["/rig/timing"]
    c.check(len(states) > 0, "no /rig/state messages")
    for topic, items in by_topic.items():
        prev = None
        for message, proto in items:
            c.check(message.log_time == message.publish_time, f"{topic} seq {message.sequence}: publish_time")
            if prev is not None:
                ok = message.log_time > prev if topic == "/rig/state" else message.log_time >= prev
                c.check(ok, f"{topic} seq {message.sequence}: log time {message.log_time} after {prev}")
            prev = message.log_time

    # Deadlines the RT loop skipped after an overrun are gaps by design: /rig/timing carries the running
    # count of missed deadlines, so a gap it explains is not a loss.
    # The count in a cycle's timing already includes the deadlines skipped right after that cycle.
    missed_at = {m.sequence: t.missed for m, t in timings}
    gaps = 0
    skipped = 0
    before = 0  # running count before the previous state's own skip
    for i, (message, s) in enumerate(states):
        where = f"/rig/state seq {message.sequence}"
        check_fields(c, s, where)
        c.check(message.sequence == s.cycle % 2**32, f"{where}: cycle {s.cycle}")
        c.check(message.log_time == s.t_ns, f"{where}: log_time {message.log_time} != t_ns {s.t_ns}")
        c.check(s.law_id in LAWS.values(), f"{where}: law_id {s.law_id}")
        if i > 0:
            step = (message.sequence - states[i - 1][0].sequence) % 2**32
            c.check(step >= 1, f"{where}: sequence repeats")
            prev_seq = states[i - 1][0].sequence
            explained = 0
            if prev_seq in missed_at:
                explained = max(missed_at[prev_seq] - before, 0)
                before = missed_at[prev_seq]
            skipped += min(explained, max(step - 1, 0))
            gaps += max(step - 1 - explained, 0)
        elif s.cycle != 0 and message.sequence in missed_at:
            # A file that starts mid-run (rotation): the first state's own skip is not known, count from it.
            before = missed_at[message.sequence]
    state_seqs = [m.sequence for m, _ in states]
    timing_seqs = [m.sequence for m, _ in timings]
    # A chunk may end between a cycle's state and its timing: a truncated file can end with one state more.
    paired = state_seqs[: len(timing_seqs)] == timing_seqs and len(state_seqs) - len(timing_seqs) in (0, int(truncated))
    c.check(paired, f"/rig/timing sequences differ from /rig/state ({len(timings)} vs {len(states)})")
    for message, t in timings:
        where = f"/rig/timing seq {message.sequence}"
        check_fields(c, t, where)
        c.check(t.latency_ns == t.woke_ns - t.deadline_ns, f"{where}: latency_ns")
        c.check(t.exec_ns == max(t.end_ns - t.woke_ns, 0), f"{where}: exec_ns")

    reported = 0
    for message, e in by_topic["/rig/events"]:
        where = f"/rig/events seq {message.sequence}"
        check_fields(c, e, where)
        c.check(1 <= e.level <= 5, f"{where}: level {e.level}")
        c.check(e.name == "rig" and e.file == "" and e.line == 0, f"{where}: name/file/line")
        c.check(e.message != "", f"{where}: empty text")
        stamp = e.timestamp.seconds * 10**9 + e.timestamp.nanos
        c.check(stamp == message.log_time, f"{where}: timestamp {stamp} != log_time {message.log_time}")
        for pattern in (DROPPED, LOST):
            m = pattern.match(e.message)
            if m:
                reported += int(m.group(1))
    c.check(
        gaps <= reported,
        f"/rig/state: {gaps} cycles missing, but the log reports only {reported} dropped or lost",
    )

    for message, p in by_topic["/rig/params"]:
        where = f"/rig/params seq {message.sequence}"
        check_fields(c, p, where)
        c.check(LAWS.get(p.law) == p.law_id, f"{where}: law {p.law!r} id {p.law_id}")
        c.check(message.sequence == p.cycle % 2**32 and message.log_time == p.t_ns, f"{where}: sequence/time")
    c.check(len(by_topic["/rig/params"]) > 0 or truncated, "no /rig/params message")

    meta = read_metadata(args.file)
    config = meta.get("config")
    if c.check(config is not None, "no \"config\" metadata record"):
        for key in CONFIG_KEYS:
            c.check(key in config, f"config metadata lacks {key}")
    if has_summary:
        c.check("timing_histograms" in meta, "no \"timing_histograms\" metadata record in a complete file")

    first = states[0][1].cycle if states else 0
    last = states[-1][1].cycle if states else 0
    status = "OK" if not c.failures else f"{len(c.failures)} FAILURES"
    print(
        f"check_mcap: {args.file}: {len(states)} states (cycles {first}..{last}), {len(timings)} timings, "
        f"{len(by_topic['/rig/events'])} events, {len(by_topic['/rig/params'])} params, "
        f"{skipped} deadlines skipped by overruns, {gaps} cycles missing ({reported} reported dropped/lost), "
        f"{'truncated' if truncated else 'summary present'}: {status}"
    )
    for text in c.failures[:MAX_REPORTED]:
        print(f"  {text}", file=sys.stderr)
    if len(c.failures) > MAX_REPORTED:
        print(f"  ... and {len(c.failures) - MAX_REPORTED} more", file=sys.stderr)
    return 1 if c.failures else 0


if __name__ == "__main__":
    sys.exit(main())
