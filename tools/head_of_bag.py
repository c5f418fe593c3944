#!/usr/bin/env python3
"""Copy the first messages of each topic of a recorded bag into a small bag (test data).

Usage: tools/head_of_bag.py BAG_FOLDER OUTPUT_FOLDER [--count 30] [--diagnostics 4]

How test/data/fig9_head is made: the recorded bytes, times, sequence numbers, schemas and
channel metadata of the first ``--count`` messages of each topic (``--diagnostics`` of
/diagnostics) of a ``sea_study`` run of config/experiments/fig9.yaml, written by
``sea_bagfile.writer.BagWriter`` in 8 KiB chunks (so that the file has several), with the
recorder's parameter snapshots.
"""

import argparse
import json
import sys

import yaml
from mcap.reader import make_reader

from sea_bagfile.cutfile import PARAMETER_SNAPSHOT
from sea_bagfile.definitions import MessageDefinition
from sea_bagfile.reader import locate_bag
from sea_bagfile.writer import BagWriter



def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='head_of_bag', description=__doc__.splitlines()[0])
    parser.add_argument('bag')
    parser.add_argument('output')
    parser.add_argument('--count', type=int, default=30)
    parser.add_argument('--diagnostics', type=int, default=4)
    args = parser.parse_args(argv)
    files = locate_bag(args.bag).files
    writer = BagWriter(args.output, chunk_size=8 * 1024)
    copied: dict[str, int] = {}
    with open(files[0], 'rb') as stream:
        reader = make_reader(stream)
        for record in reader.iter_metadata():
            if record.name == PARAMETER_SNAPSHOT:
                writer.add_parameter_snapshot(record.metadata['node'],
                                              int(record.metadata['time_ns']),
                                              json.loads(record.metadata['parameters']))
        summary = reader.get_summary()
        for channel in sorted(summary.channels.values(), key=lambda c: c.id):
            # In the recorded bag's channel order (the order sea_record subscribed).
            schema = summary.schemas[channel.schema_id]
            definition = MessageDefinition(schema.name, schema.encoding,
                                           schema.data.decode('utf-8'), ())
            profiles = yaml.safe_load(channel.metadata['offered_qos_profiles']) or []
            writer.add_topic(channel.topic, definition, profiles,
                             channel.metadata['topic_type_hash'])
            copied[channel.topic] = 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            limit = args.diagnostics if channel.topic == '/diagnostics' else args.count
            if copied[channel.topic] >= limit:
                continue
            writer.write(channel.topic, message.log_time, message.publish_time, message.data,
                         message.sequence)
            copied[channel.topic] += 1
    written = writer.close()
    print(f'{args.output}: {written["message_count"]} messages, {copied}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
