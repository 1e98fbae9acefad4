"""A folder of buildings: City3D's real AHN scans (beside the project), one model each.

    python examples/batch_folder.py --out examples/out/city3d --limit 10 --workers 2

Uses ``reconstruct_files``: a progress bar, a wall-clock limit a building, and
``summary.csv`` listing every building, failed ones with their error.
"""

import argparse
import sys
from pathlib import Path

import o3d_building as ob

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "city3d"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default=str(DATA), help="folder of .ply buildings")
    parser.add_argument("--out", default="examples/out/city3d", help="folder for the models")
    parser.add_argument("--limit", type=int, default=None, help="the first N buildings only")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    files = sorted(Path(args.data).glob("*.ply"))[: args.limit]
    if not files:
        print(f"{args.data} holds no .ply buildings (City3D's set lives beside the project)", file=sys.stderr)
        return 0
    items = ob.reconstruct_files(files, args.out, fmt=".city.json", workers=args.workers, epsg=7415, progress=True)
    ok = sum(item.ok for item in items)
    print(f"{ok}/{len(items)} buildings modelled; {Path(args.out) / 'summary.csv'} lists each")
    return 0


if __name__ == "__main__":
    sys.exit(main())
