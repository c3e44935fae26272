"""Headless Chromium through selenium and Debian's chromium-driver, for the report tests."""

from __future__ import annotations

import shutil
import tempfile
from contextlib import contextmanager

FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--window-size=1600,1300")


def missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    for exe in ("chromium", "chromedriver"):
        if shutil.which(exe) is None:
            return f"{exe} not found (Debian: apt-get install -y chromium chromium-driver; .ci/run does it)"
    return None


@contextmanager
def chromium():
    """A selenium Chrome driver on the system chromium, with a fresh profile; yields the driver."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    with tempfile.TemporaryDirectory(prefix="etp_chromium_") as profile:
        opts = webdriver.ChromeOptions()
        opts.binary_location = shutil.which("chromium")
        for f in FLAGS:
            opts.add_argument(f)
        opts.add_argument(f"--user-data-dir={profile}")
        opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        driver = webdriver.Chrome(options=opts, service=Service(shutil.which("chromedriver")))
        try:
            yield driver
        finally:
            driver.quit()


def console_errors(driver) -> list[str]:
    """Console messages of level SEVERE since the last call (JS errors, failed loads)."""
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
