#!/usr/bin/env python3
"""Validate every message of a pointwise recording with tools pointwise did not write.

Reads the MCAP file with the standard Python reader (PyPI `mcap`) and checks
each message against the schema stored beside its channel:

* `jsonschema` schemas (the `pointwise.*` channels): the schema itself must be
  a valid JSON Schema that rejects an empty object, and every message must
  validate against it (PyPI `jsonschema`, the validator the schema's
  `$schema` names);
* `protobuf` schemas (the `foxglove.*` channels): the message type is built
  from the FileDescriptorSet embedded in the file (PyPI `protobuf`), every
  message must parse, carry no field the descriptor does not know, and
  serialise back to the same bytes.

Prints one JSON line with the counts per schema; exits 1 at the first invalid
message (naming it), 2 when the file holds no message.

    python3 validate_recording.py run.mcap
"""

import json
import sys

import jsonschema
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.unknown_fields import UnknownFieldSet
from mcap.reader import make_reader


def fail(text):
    print(f"invalid: {text}", file=sys.stderr)
    sys.exit(1)


class JsonChecker:
    def __init__(self, schema):
        self.schema = json.loads(schema.data)
        cls = jsonschema.validators.validator_for(self.schema)
        cls.check_schema(self.schema)
        self.validator = cls(self.schema)
        if self.validator.is_valid({}):
            fail(f"schema {schema.name} accepts an empty object (no required fields)")

    def check(self, data):
        value = json.loads(data)
        errors = sorted(self.validator.iter_errors(value), key=lambda e: list(e.path))
        if errors:
            e = errors[0]
            return f"{'/'.join(map(str, e.path)) or '(root)'}: {e.message}"
        return None


class ProtobufChecker:
    def __init__(self, schema):
        files = descriptor_pb2.FileDescriptorSet()
        files.ParseFromString(schema.data)
        pool = descriptor_pool.DescriptorPool()
        for f in files.file:
            pool.Add(f)
        self.cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))

    def check(self, data):
        message = self.cls()
        try:
            message.ParseFromString(data)
        except Exception as e:  # the protobuf runtime's DecodeError and kin
            return f"does not parse: {e}"
        if len(UnknownFieldSet(message)) != 0:
            return "has fields its descriptor does not define"
        if message.SerializeToString() != data:
            return "does not serialise back to the same bytes"
        return None


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    checkers = {}
    counts = {}
    first_log_time = None
    with open(sys.argv[1], "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if schema is None:
                fail(f"channel {channel.topic} has no schema")
            checker = checkers.get(schema.id)
            if checker is None:
                if schema.encoding == "jsonschema" and channel.message_encoding == "json":
                    checker = JsonChecker(schema)
                elif schema.encoding == "protobuf" and channel.message_encoding == "protobuf":
                    checker = ProtobufChecker(schema)
                else:
                    fail(f"{channel.topic}: unexpected encodings {schema.encoding}/{channel.message_encoding}")
                checkers[schema.id] = checker
            error = checker.check(message.data)
            if error:
                fail(f"{channel.topic} message {message.sequence} ({schema.name}): {error}")
            # Unix-epoch log times (after 2020-01-01), not CLOCK_MONOTONIC.
            if message.log_time < 1_577_836_800 * 10**9:
                fail(f"{channel.topic} message {message.sequence}: log time {message.log_time} is not Unix-epoch ns")
            first_log_time = message.log_time if first_log_time is None else min(first_log_time, message.log_time)
            counts[schema.name] = counts.get(schema.name, 0) + 1
    total = sum(counts.values())
    if total == 0:
        print("no messages", file=sys.stderr)
        sys.exit(2)
    print(json.dumps({"messages": total, "validated": total, "by_schema": counts, "first_log_time": first_log_time}))


if __name__ == "__main__":
    main()
