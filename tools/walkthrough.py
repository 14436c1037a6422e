"""A walkthrough of the dashboard as a new user sees it: one full-page screenshot per page.

Starts the real system (`python -m app serve`, app + workers) on a temporary data dir on
127.0.0.1 with the test suite's helpers, makes a little real data through the API and worker
jobs (a 2-episode scripted dataset with small cameras, a smoke training, a 2-trial evaluation
and a scripted baseline, a one-cell study, a 1-seed calibration, two analyses), and drives
Debian's Chromium through Playwright over every page. Writes docs/walkthrough/<nn>-<page>.png
and stops what it started.

    .venv/bin/python tools/walkthrough.py [--out docs/walkthrough]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from tests.conftest import wait_until  # noqa: E402  (the repository's own test helpers)
from tests.e2e.conftest import CHROMIUM_ARGS, RunningSystem  # noqa: E402

WIDTH = 1280
MAX_BYTES = 400_000
FINAL = ("succeeded", "failed", "cancelled", "blocked")
TRAIN_OVERRIDES = {
    "train.num_steps": 40,
    "train.log_every": 5,
    "train.val_every": 20,
    "train.checkpoint_every": 40,
}
STUDY_YAML = """
name: walkthrough-study
source: {{kind: dataset, dataset_id: {dataset_id}}}
sizes: [2]
levels: [{{name: L0, eta: 0.0}}]
train: {{preset: smoke, overrides: {{train.num_steps: 30, train.checkpoint_every: 30}}}}
evaluation: {{n_trials: 1, max_duration_s: 6.0}}
analysis: false
"""


@dataclass
class Walk:
    """The running system, the browser page and what was noticed on the way."""

    url: str
    page: object  # playwright Page
    out: Path
    notes: list[str] = field(default_factory=list)
    shots: list[tuple[str, str]] = field(default_factory=list)

    def api(self, method: str, path: str, **kw: object) -> dict | list:
        r = httpx.request(method, f"{self.url}{path}", timeout=60, **kw)
        r.raise_for_status()
        return r.json()

    def job(self, kind: str, params: dict) -> int:
        return self.api("POST", "/api/jobs", json={"kind": kind, "params": params})["id"]

    def wait_job(self, job_id: int, timeout: float = 900) -> dict:
        def done() -> dict | None:
            j = self.api("GET", f"/api/jobs/{job_id}")
            return j if j["state"] in FINAL else None

        j = wait_until(done, timeout=timeout, interval=1.0, what=f"job {job_id}")
        if j["state"] != "succeeded":
            self.notes.append(f"job {job_id} ({j['kind']}) ended {j['state']}: {j.get('error')}")
        return j

    def shot(self, name: str, path: str, ready: Callable[[], None] | None = None) -> None:
        """Open `path`, let `ready` wait for what the page draws, save a full-page PNG."""
        page = self.page
        if path:
            page.goto(f"{self.url}{path}", wait_until="load")
        try:
            if ready:
                ready()
            page.wait_for_timeout(800)  # plotly transitions, late fetches
        except Exception as e:  # noqa: BLE001 - a page that does not get ready is still shot
            self.notes.append(f"{name}: not ready ({type(e).__name__}: {str(e).splitlines()[0]})")
        target = self.out / f"{name}.png"
        page.screenshot(path=str(target), full_page=True)
        shrink(target)
        self.shots.append((name, path))
        print(f"shot {target.name} ({target.stat().st_size // 1000} kB)", flush=True)


def shrink(path: Path) -> None:
    """Keep a PNG under MAX_BYTES: a 256-colour palette first, then a smaller width."""
    if path.stat().st_size <= MAX_BYTES:
        return
    try:
        from PIL import Image
    except ImportError:
        return
    img = Image.open(path).convert("RGB")
    img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    scale = 1.0
    while path.stat().st_size > MAX_BYTES and scale > 0.4:
        scale *= 0.8
        small = img.resize((int(img.width * scale), int(img.height * scale)), Image.LANCZOS)
        small.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def chromium() -> str:
    """The browser the e2e tests drive, found (or installed) by tools/ensure_browser.sh."""
    venv_py = REPO / ".venv/bin/python"
    out = subprocess.run(
        [str(REPO / "tools/ensure_browser.sh"), str(venv_py)],
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.strip().splitlines()[-1]


def viser_ready(page, frame: str, text: str | None = None) -> None:  # noqa: ANN001
    """A viser view in iframe `frame` is shown, its canvas up (and `text` drawn)."""
    page.wait_for_selector(f"{frame}:not([hidden])", timeout=120_000)
    view = page.frame_locator(frame)
    view.locator("canvas").first.wait_for(state="visible", timeout=90_000)
    if text:
        view.get_by_text(text, exact=True).first.wait_for(timeout=60_000)
    # headless Chromium renders WebGL in software, and viser says so in a toast: close it
    toast = view.locator("#webgl-software-rendering")
    try:
        toast.wait_for(timeout=10_000)
        toast.locator("button").first.click()
        toast.wait_for(state="detached", timeout=5000)
    except Exception as e:  # noqa: BLE001 - no toast (a GPU, another viser): the shot shows it
        print(f"viser's WebGL toast not closed: {type(e).__name__}", file=sys.stderr)
    page.wait_for_timeout(3000)  # the scene's meshes arrive after the canvas


def run(w: Walk) -> None:
    page = w.page
    gen = w.job(
        "generate_demos",
        {
            "name": "walkthrough-demos",
            "n_episodes": 2,
            "seed": 1,
            "obs_mode": "image",
            "image_size": 64,
        },
    )
    w.wait_job(gen, timeout=600)
    ds = w.api("GET", "/api/datasets")[0]
    detail = w.api("GET", f"/api/datasets/{ds['id']}")
    episode_id = detail["episodes"][0]["id"]

    # Batch jobs queue up behind each other; the pages below are shot while they run.
    train = w.job(
        "train_policy",
        {
            "dataset_id": ds["id"],
            "preset": "smoke",
            "name": "walkthrough-smoke",
            "overrides": TRAIN_OVERRIDES,
        },
    )
    study = w.api(
        "POST",
        "/api/studies",
        content=STUDY_YAML.format(dataset_id=ds["id"]),
        headers={"content-type": "application/yaml"},
    )
    calib = w.job(
        "calibrate_grasp",
        {"world": "firm-16N", "n_seeds": 1, "n_magnitudes": 2, "max_offset_cm": 1.0},
    )

    w.shot(
        "02-datasets",
        "/datasets",
        lambda: page.wait_for_selector("#datasets-table a", timeout=30_000),
    )
    w.shot(
        "03-dataset-detail",
        f"/datasets/{ds['id']}",
        lambda: (
            page.wait_for_selector("#frames img", timeout=30_000),
            page.wait_for_selector("#plot-arm-left .main-svg", timeout=30_000),
        ),
    )

    # Teleop: start a session from the page's form, as a user would.
    page.goto(f"{w.url}/teleop")
    page.fill("#tel-idle", "300")
    page.fill("#tel-dataset", "walkthrough-teleop")
    page.click("#teleop-start")
    w.shot("04-teleop", "", lambda: viser_ready(page, "#teleop-frame", "Start recording"))
    page.click("#teleop-stop")
    page.wait_for_function(
        "() => document.querySelector('#teleop-job').textContent === 'none'", timeout=60_000
    )

    # Hardware: a simulated cell (PyBullet drivers inside the worker), hold mode.
    page.goto(f"{w.url}/hardware")
    page.check("#hw-sim")
    page.click("#hw-start")
    w.shot(
        "05-hardware",
        "",
        lambda: page.wait_for_function(
            "() => /streaming/.test(document.querySelector('#hw-status').textContent)"
            " && document.querySelectorAll('#hw-devices tbody tr').length >= 4",
            timeout=120_000,
        ),
    )
    page.wait_for_timeout(1500)
    if page.is_enabled("#hw-estop"):
        page.click("#hw-estop")

    # Training: the form filled as a new user would, then the run page when it is done.
    def training_form() -> None:
        page.wait_for_selector("#policies-table", timeout=10_000)
        page.select_option("#train-dataset", value=str(ds["id"]))
        page.select_option("#train-preset", "smoke")
        page.fill("#train-overrides", '{"train.num_steps": 40}')

    w.shot("06-training", "/training", training_form)
    w.wait_job(train)
    policy_id = next(
        p["id"] for p in w.api("GET", "/api/policies") if p["name"] == "walkthrough-smoke"
    )
    w.shot(
        "07-training-run",
        f"/training/{policy_id}",
        lambda: page.wait_for_selector("#run-state:text('succeeded')", timeout=60_000),
    )

    ev = w.job("evaluate", {"policy_id": policy_id, "n_trials": 2, "max_duration_s": 8.0})
    base = w.job("evaluate", {"baseline": "scripted", "n_trials": 2, "max_duration_s": 20.0})
    run_id = w.wait_job(ev)["result"]["run_id"]
    w.wait_job(w.job("analyze_run", {"run_id": run_id, "n_boot": 100, "n_perm": 99}))

    def study_done() -> bool:
        st = w.api("GET", f"/api/studies/{study['id']}")
        return st["state"] in FINAL

    wait_until(study_done, timeout=900, interval=2.0, what="the study")
    st = w.api("GET", f"/api/studies/{study['id']}")
    if st["state"] != "succeeded":
        w.notes.append(f"study {study['id']} ended {st['state']}")
    study_run = next((c["run_id"] for c in st["cells"] if c.get("run_id")), None)
    if study_run:
        w.wait_job(w.job("analyze_run", {"run_id": study_run, "n_boot": 100, "n_perm": 99}))
    w.wait_job(calib)
    base_run = (w.wait_job(base).get("result") or {}).get("run_id")

    def eval_form() -> None:
        page.wait_for_selector("#runs-table tr[data-run-id]", timeout=10_000)
        page.select_option("#eval-policy", value=str(policy_id))
        page.fill("#eval-trials", "2")

    w.shot("08-evaluation", "/evaluation", eval_form)
    w.shot(
        "09-evaluation-run",
        f"/evaluation/{run_id}",
        lambda: page.wait_for_selector(
            "#success-bar .barlayer .trace", state="attached", timeout=30_000
        ),
    )
    runs = ",".join(str(r) for r in (base_run, run_id, study_run) if r)
    w.shot(
        "10-compare",
        f"/evaluation/compare?runs={runs}",
        lambda: page.wait_for_selector("#compare-table tbody tr", timeout=30_000),
    )

    def studies_form() -> None:
        page.wait_for_selector("#study-form", timeout=10_000)
        page.select_option("#train-preset", "smoke")
        page.check("#exec-plain")
        page.check("#exec-project")

    w.shot("11-studies", "/studies", studies_form)
    w.shot(
        "12-study",
        f"/studies/{study['id']}",
        lambda: page.wait_for_selector("#study-state:text('succeeded')", timeout=30_000),
    )
    w.shot(
        "13-calibration",
        "/calibration",
        lambda: page.wait_for_selector("#fail-plot .main-svg", timeout=30_000),
    )
    w.shot("01-index", "/")  # last of the data pages, so that its counts are not all 0
    w.shot("14-jobs", "/jobs", lambda: page.wait_for_selector("#jobs-table tr td", timeout=30_000))
    w.shot(
        "15-api-docs",
        "/docs",
        lambda: page.wait_for_selector(".swagger-ui .opblock", timeout=30_000),
    )
    w.shot(
        "16-replay",
        f"/replay/episodes/{episode_id}",
        lambda: viser_ready(page, "#replay-frame", "Playing"),
    )
    if page.is_enabled("#replay-stop"):
        page.click("#replay-stop")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs/walkthrough")
    ap.add_argument("--workers", type=int, default=1, help="batch workers under app serve")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    from playwright.sync_api import sync_playwright

    tmp = Path(tempfile.mkdtemp(prefix="clab-walkthrough-"))
    data_dir = tmp / "var"
    data_dir.mkdir()
    t0 = time.monotonic()
    system = RunningSystem(data_dir, workers=args.workers)
    try:
        system.wait_ready()
        with sync_playwright() as pw:
            browser = pw.chromium.launch(
                executable_path=chromium(), headless=True, args=CHROMIUM_ARGS
            )
            try:
                page = browser.new_page(viewport={"width": WIDTH, "height": 800})
                w = Walk(system.url, page, args.out)
                page.on("pageerror", lambda e: w.notes.append(f"JS error on {page.url}: {e}"))
                run(w)
            finally:
                browser.close()
    finally:
        system.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"walkthrough: {len(w.shots)} pages in {time.monotonic() - t0:.0f} s")
    for n in w.notes:
        print("note:", n)
    return 1 if w.notes else 0  # a failed job, a page that never got ready, a JS error


if __name__ == "__main__":
    sys.exit(main())
