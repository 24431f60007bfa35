"""Screenshots of every page of the planner for docs/app.md (docs/figures/app_*.png).

Starts ``streamlit run app/streamlit_app.py`` on a free localhost port with the PACKAGED
error tables, drives it with Playwright in Debian's headless Chromium (/usr/bin/chromium;
scripts/install_browser.sh), on the demo night 2027-03-16 at Kitt Peak (NEID HR).

Run:  python docs/figures/app_screenshots.py            # every page
      python docs/figures/app_screenshots.py semester   # only the Semester page
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "figures"
sys.path.insert(0, str(ROOT / "tests"))

from test_app_e2e import CHROMIUM, CHROMIUM_ARGS, free_port, set_night, wait_idle  # noqa: E402

EPOCHS = """target,time,exptime_s,rv_ms,rv_err_ms
bet Vir,2027-03-17T06:00:00,600,1.02,0.30
bet Vir,2027-03-19T07:10:00,600,0.45,0.30
bet Vir,2027-03-21T06:40:00,600,1.90,0.30
bet Vir,2027-03-23T07:30:00,600,-0.25,0.30
bet Vir,2027-03-25T05:50:00,600,0.10,0.30
bet Vir,2027-04-02T05:00:00,600,-0.40,0.30
bet Vir,2027-04-09T04:30:00,600,0.33,0.30
61 UMa,2027-03-19T05:00:00,900,0.10,0.50
61 UMa,2027-03-22T05:40:00,900,0.90,0.50
61 UMa,2027-04-05T04:20:00,900,-0.30,0.50
"""


def main(only=None):
    from playwright.sync_api import sync_playwright

    port = free_port()
    env = dict(os.environ, STREAMLIT_BROWSER_GATHER_USAGE_STATS="false")
    proc = subprocess.Popen(
        [sys.executable, "-m", "streamlit", "run", str(ROOT / "app" / "streamlit_app.py"),
         "--server.port", str(port), "--server.address", "127.0.0.1",
         "--server.headless", "true", "--server.fileWatcherType", "none"],
        env=env, cwd=str(ROOT), stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(200):
            try:
                with urllib.request.urlopen(f"{url}/_stcore/health", timeout=2) as r:
                    if r.read().strip() == b"ok":
                        break
            except OSError:
                time.sleep(0.3)
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            page = b.new_page(viewport={"width": 1500, "height": 2300})
            page.goto(url, timeout=120_000)
            page.get_by_text("Target list").wait_for(timeout=120_000)
            wait_idle(page)
            set_night(page, 2027, 3, 16)
            page.get_by_text("Exposures queued").wait_for(timeout=120_000)

            def shot(stem):
                wait_idle(page)
                page.wait_for_timeout(2000)
                page.screenshot(path=str(OUT / f"app_{stem}.png"), full_page=True)
                print("wrote", OUT / f"app_{stem}.png")

            if only is None:
                shot("tonight")
            # the demo list over 2027A, every night, the page's defaults (5-min slots)
            if only in (None, "semester"):
                page.locator('[data-testid="stSidebar"]').get_by_text(
                    "Semester", exact=True).click()
                wait_idle(page)
                page.get_by_role("button", name="Plan the semester").click()
                page.get_by_text("Visits planned", exact=True).wait_for(timeout=600_000)
                shot("semester")
            if only == "semester":
                b.close()
                return

            for name, stem, wait_text in (("Target explorer", "explorer", "Over the semester"),
                                          ("Tables", "tables", "Curves"),
                                          ("Feasibility", "feasibility", "Hours under budget")):
                page.locator('[data-testid="stSidebar"]').get_by_text(name, exact=True).click()
                wait_idle(page)
                page.get_by_text(wait_text).first.wait_for(timeout=300_000)
                shot(stem)
                if name == "Target explorer":
                    for tab, suffix in (("Over the semester", "semester"),
                                        ("dv against date", "dv"),
                                        ("Error against dv", "error_dv")):
                        page.get_by_role("tab", name=tab).click()
                        shot(f"explorer_{suffix}")
            page.locator('[data-testid="stSidebar"]').get_by_text("Audit", exact=True).click()
            wait_idle(page)
            with tempfile.TemporaryDirectory() as tmp:
                epochs = Path(tmp) / "epochs.csv"
                epochs.write_text(EPOCHS)
                page.locator('[data-testid="stMain"] input[type="file"]').set_input_files(
                    str(epochs))
                page.get_by_text("Per epoch", exact=True).wait_for(timeout=120_000)
                shot("audit")
            b.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
