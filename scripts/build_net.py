"""Rebuild a shipped network's .net.xml from its plain-XML sources with the eclipse-sumo
wheel's netconvert.

    python scripts/build_net.py            # the default crossing
    python scripts/build_net.py --check    # exit 1 if the shipped net differs from a rebuild
"""

from __future__ import annotations

import argparse
import sys

from sumo_net.netbuild import build_shipped, shipped_matches_sources


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name", nargs="?", default="crossing", help="shipped network name")
    parser.add_argument("--check", action="store_true", help="only compare, do not write")
    args = parser.parse_args()
    if args.check:
        ok = shipped_matches_sources(args.name)
        print(f"{args.name}: shipped net {'matches' if ok else 'DIFFERS FROM'} its sources")
        return 0 if ok else 1
    print(f"wrote {build_shipped(args.name)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
