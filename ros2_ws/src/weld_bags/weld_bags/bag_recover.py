"""bag_recover: rewrite what is intact of a cut-short or corrupt bag as a complete bag.

    bag_recover BAG [-o OUT.mcap] [--overwrite]

What ``mcap recover`` does, in rosbag2's layout: every message of every intact record (chunks
before the cut, chunks after a corrupt one) is written to a new file with the same topics,
types, message definitions, type hashes and offered QoS, and the file gets the final rosbag2
metadata record, a summary and a footer, so that ``ros2 bag play``, ``mcap`` and any other MCAP
reader open it. The input is only read. Exit 0 recovered (something was lost or not, it says),
2 bad input (not an MCAP file, nothing recoverable, OUT exists).
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

from weld_bags.bag_format import METADATA_VERSION
from weld_bags.bag_reader import BagReader
from weld_bags.bag_writer import BagWriter
from weld_bags.errors import BagError


@dataclasses.dataclass(frozen=True)
class Recovery:
    """What a recovery kept and lost."""

    output: pathlib.Path
    messages: int                 # messages written
    topics: int
    skipped_records: int          # corrupt records skipped in the middle of the file
    stop_reason: str | None       # where reading stopped early (a cut file), None = at the end
    was_complete: bool            # the input already had a summary and footer

    def describe(self) -> str:
        losses = []
        if self.skipped_records:
            losses.append(f'{self.skipped_records} corrupt record(s) skipped')
        if self.stop_reason:
            losses.append(self.stop_reason)
        state = 'nothing lost' if not losses else '; '.join(losses)
        return (f'{self.output}: {self.messages} messages on {self.topics} topics '
                f'recovered ({state})')


def recover(source: str | pathlib.Path, output: str | pathlib.Path,
            overwrite: bool = False, on_warning=None) -> Recovery:
    """Copy every intact message of ``source`` into a complete rosbag2 MCAP file ``output``.

    :raises BagError: the input is not MCAP, holds nothing recoverable, or output exists
    """
    reader = BagReader(source, on_warning=on_warning)
    out = pathlib.Path(output)
    if out.resolve() == reader.path.resolve():
        raise BagError(f'{out}: recover into another file than the bag being read')
    distro = (reader.metadata or {}).get('ros_distro') or None
    version = reader.metadata_version if reader.metadata_version in (8, 9) else \
        METADATA_VERSION
    added: set[str] = set()
    count = 0
    with BagWriter(out, ros_distro=distro, metadata_version=version,
                   overwrite=overwrite) as writer:
        def add(name: str) -> None:
            info = reader.topics[name]
            writer.add_topic(name, info.type, info.offered_qos_profiles,
                             definition=info.definition,
                             type_hash=info.type_description_hash,
                             serialization_format=info.serialization_format)
            added.add(name)

        for m in reader.messages():
            if m.topic not in added:
                add(m.topic)
            writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
            count += 1
        for name in reader.topics:           # topics with no intact message keep their channel
            if name not in added:
                add(name)
    if count == 0 and not added:
        out.unlink(missing_ok=True)
        raise BagError(f'{reader.path}: nothing recoverable '
                       f'({reader.stop_reason or "no messages"})')
    return Recovery(output=out, messages=count, topics=len(added),
                    skipped_records=reader.skipped_records, stop_reason=reader.stop_reason,
                    was_complete=reader.complete)


def default_output(source: pathlib.Path) -> pathlib.Path:
    """BAG.mcap -> BAG.recovered.mcap beside it."""
    return source.with_name(source.stem + '.recovered.mcap')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='bag_recover',
        description='Rewrite the intact part of a cut-short or corrupt rosbag2 MCAP bag as a '
                    'complete bag (summary, footer, rosbag2 metadata) that every MCAP reader '
                    'and ros2 bag play opens. The input is only read.')
    parser.add_argument('bag', help='the damaged .mcap file (or rosbag2 bag folder)')
    parser.add_argument('-o', '--output', help='the recovered file (default: '
                        'BAG.recovered.mcap beside the input)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace OUTPUT if it exists (default: refuse, exit 2)')
    args = parser.parse_args(argv)
    source = pathlib.Path(args.bag)
    output = pathlib.Path(args.output) if args.output else default_output(source)
    try:
        result = recover(source, output, overwrite=args.overwrite,
                         on_warning=lambda text: print(f'bag_recover: {text}',
                                                       file=sys.stderr))
    except BagError as exc:
        print(f'bag_recover: {exc}', file=sys.stderr)
        return 2
    print(result.describe())
    return 0


if __name__ == '__main__':
    sys.exit(main())
