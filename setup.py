"""The one compiled part: ORCAPolicy's decision loop in C (agents/policies/orca/_compiled.c).

Everything else about the package is in pyproject.toml. The loop is float for float the numpy
kernels of agents/policies/orca/solver.py, so it must be compiled without contraction into fused
multiply-adds (they round differently). It is optional: without a C compiler the install goes
on and ORCAPolicy uses the numpy path (the same results, slower).
"""

import sys

from setuptools import Extension, setup

FLAGS = [] if sys.platform == "win32" else ["-O2", "-ffp-contract=off", "-fno-fast-math"]

setup(
    ext_modules=[
        Extension(
            "crowdnav_pz.agents.policies.orca._compiled",
            sources=["agents/policies/orca/_compiled.c"],
            extra_compile_args=FLAGS,
            libraries=[] if sys.platform == "win32" else ["m"],
            optional=True,
        )
    ]
)
