"""``rdv scenario check FILE ...`` and ``rdv scenario schema``: validate scenario files
(every error, one line each, naming the file and the field; exit 0 or 2) and print the
format as a JSON Schema (:func:`rdv.scenario.loader.scenario_schema`), the one committed
as docs/scenario.schema.json, for an editor to validate against."""

from __future__ import annotations

import argparse
import json
import sys

from rdv.comms.config import ConfigError

__all__ = ["add_arguments", "main"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    c = sub.add_parser("check", help="validate scenario files: every error, one per line",
                       description="validate scenario files (paths, or shipped names): "
                                   "exit 0 when all are valid, else 2 with every error")
    c.add_argument("files", nargs="+", metavar="FILE|NAME")
    sub.add_parser("schema", help="print the scenario format as a JSON Schema",
                   description="print the scenario format as a JSON Schema (draft 2020-12)")


def main(args: argparse.Namespace) -> int:
    from rdv.scenario.loader import ConfigErrors, load_scenario, scenario_schema

    if args.action == "schema":
        sys.stdout.write(json.dumps(scenario_schema(), indent=2, ensure_ascii=False) + "\n")
        return 0
    found: list[ConfigError] = []
    for name in args.files:
        try:
            scn = load_scenario(name)
        except ConfigErrors as errs:
            found.extend(errs.errors)
            continue
        except ConfigError as err:
            found.append(err)
            continue
        if not args.quiet:
            print(f"{scn.source}: ok ({len(scn.agents)} agents, {scn.dim}-D)")
    if found:
        raise ConfigErrors(found) if len(found) > 1 else found[0]
    return 0
