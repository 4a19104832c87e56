"""Overhead of the app's rate limits (study.app.ratelimit, study.app.auth): microseconds per call.

What a console login try or a participant-link visit pays for the limits, to compare with what it
pays anyway (a bcrypt check ~300 ms, a token lookup ~1 ms). No database, no Streamlit.

usage: python benchmarks/speed/bench_doors.py [--n 200000]
"""

from __future__ import annotations

import argparse
import timeit

from study.app import auth
from study.app.ratelimit import Throttle, VisitCounter


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200_000, help="calls per measurement")
    n = parser.parse_args().n
    throttle, visits = Throttle(), VisitCounter()
    cases = {
        "login: wait check (every try)": lambda: throttle.wait_s("10.0.0.1"),
        "login: count a failure": lambda: throttle.failure("10.0.0.1"),
        "link: limit check + count a bad visit": lambda: (visits.allowed("10.0.0.2"), visits.visit("10.0.0.2")),
        "link: good token through token_check": lambda: auth.token_check("t", "10.0.0.3", lambda _: True),
    }
    for name, fn in cases.items():
        best = min(timeit.repeat(fn, number=n, repeat=3)) / n * 1e6
        print(f"{name:<42} {best:6.2f} us/call")


if __name__ == "__main__":
    main()
