"""`python -m worker`: run a worker that drains the job queue (see worker/cli.py)."""

from worker.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
