"""``python -m benchmarks``: every benchmark in one table and ``benchmarks/results.json``."""

from benchmarks.suite import main

if __name__ == "__main__":
    main()
