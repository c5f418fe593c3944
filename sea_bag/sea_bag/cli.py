"""sea_bag: ``ros2 bag``'s verbs for the stack's bags, where rosbag2 is not installable.

``ros2 run sea_bag sea_bag VERB ...`` with the verbs of ros2bag (``info``, ``play``) and
``replay`` (a recorded run fed through a fresh controller). Each verb is a module of this
package with ``add_arguments(parser)`` and ``main(args) -> int``, as ros2cli's verb
extensions are (ros2cli/ros2cli/verb/__init__.py): the dispatcher imports only the verb
that runs, so ``sea_bag info`` never loads rclpy.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

__all__ = ['VERBS', 'main']

#: The verbs, in the order of ``sea_bag --help``: module name and one-line help.
VERBS = {
    'info': 'print what a bag holds, as ros2 bag info does',
    'play': 'publish a bag\'s messages onto their topics, as ros2 bag play does',
    'replay': 'feed a recorded run through a fresh sea_control_node and compare the commands',
}


def _parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    parser = argparse.ArgumentParser(prog='sea_bag',
                                     description=__doc__.splitlines()[0].replace('``', ''))
    verbs = parser.add_subparsers(dest='verb', metavar='VERB', title='verbs')
    return parser, verbs


def main(argv=None) -> int:
    """Entry point of ``ros2 run sea_bag sea_bag``: exit code of the verb, 2 for bad usage."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser, verbs = _parser()
    modules = {}
    # Only the verb named on the command line is imported (and given its arguments); the
    # others appear in --help by name.
    chosen = next((arg for arg in argv if not arg.startswith('-')), None)
    for name, text in VERBS.items():
        sub = verbs.add_parser(name, help=text, description=text)
        if name == chosen:
            try:
                modules[name] = importlib.import_module(f'sea_bag.{name}')
            except ModuleNotFoundError as error:
                if error.name != f'sea_bag.{name}':
                    raise
                print(f'sea_bag {name}: error: this verb is not installed (no module '
                      f'sea_bag.{name})', file=sys.stderr)
                return 2
            modules[name].add_arguments(sub)
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(modules[args.verb].main(args) or 0)
    except BrokenPipeError:
        # The reader of stdout left (``sea_bag info BAG | head``): stop quietly, and keep
        # Python from failing again on flushing stdout at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == '__main__':
    raise SystemExit(main())
