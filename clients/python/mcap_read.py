#!/usr/bin/env python3
"""Open a run's `run.mcap` with the reference Python reader (PyPI `mcap`),
the way tools that seek do: `make_reader` on a file reads the summary first
and then each chunk through its index.

    python3 mcap_read.py FILE

prints one JSON object: the summary's statistics (message count, chunk
count, messages per topic) and the messages read through the chunk indexes,
per topic. Exit 1 when the reader cannot open the file (a file without its
summary and footer: `rrr-lab recover --run DIR` finishes it), 2 on bad
arguments.
"""

import json
import sys


def main(argv):
    if len(argv) != 2 or argv[1].startswith("-"):
        print("usage: mcap_read.py FILE", file=sys.stderr)
        return 2
    from mcap.reader import make_reader

    try:
        with open(argv[1], "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                print(f"mcap_read.py: {argv[1]}: no summary", file=sys.stderr)
                return 1
            topics = {c.id: c.topic for c in summary.channels.values()}
            stats = summary.statistics
            read = {}
            for _schema, channel, _message in reader.iter_messages():
                read[channel.topic] = read.get(channel.topic, 0) + 1
    except Exception as e:  # the reader's own errors: the file is not whole
        print(f"mcap_read.py: {argv[1]}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(
        json.dumps(
            {
                "message_count": stats.message_count,
                "chunk_count": stats.chunk_count,
                "chunk_indexes": len(summary.chunk_indexes),
                "statistics_per_topic": {
                    topics[i]: n for i, n in stats.channel_message_counts.items()
                },
                "read_per_topic": read,
            },
            sort_keys=True,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
