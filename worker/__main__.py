"""`python -m worker`: run a worker that drains the job queue (see worker/cli.py)."""

import os

# Before anything loads torch's OpenMP runtime: busy-waiting OpenMP threads on a machine with
# no free core made a 2-thread training step 20-25x slower (docs/results.md, "The image preset");
# passive waiting costs a few percent at most there. An explicit setting is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from worker.cli import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
