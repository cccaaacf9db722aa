"""The self-organization study of Zhang et al. (2018) as a readable script.

Same specimen, four fragment configurations (4, 9, 21, 45), everything else equal, each an
ensemble over breakage seeds; then every measurement compared. Equivalent to
``pycrush study STUDY_FILE``:

    python workflows/self_organization.py inputs/self_organization_small.toml --jobs 2
"""
import argparse
import sys

from pycrush.study import run_study


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", nargs="?", default="inputs/self_organization_small.toml")
    p.add_argument("--executor", default=None)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--mpi", type=int, default=1)
    p.add_argument("--resume", action="store_true")
    args = p.parse_args(argv)
    # 1. one specimen per distinct preparation (runs/<name>/specimens/)
    # 2. one compression of it per configuration and seed (runs/<name>/runs/<variant>/seed-N)
    # 3. analysis of each run, ensemble means and their differences (runs/<name>/report/)
    result = run_study(args.study, executor=args.executor, jobs=args.jobs, mpi=args.mpi,
                       resume=args.resume)
    print(result)
    return 1 if result["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
