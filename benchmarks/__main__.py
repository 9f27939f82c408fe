"""``python -m crowdnav_pz.benchmarks``: every benchmark in one table and
``benchmarks/results.json``."""

from crowdnav_pz.benchmarks.suite import main

if __name__ == "__main__":
    main()
