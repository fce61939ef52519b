// What both page checks share: Debian's Chromium started as this machine needs it (no
// background networking: the network here is closed), a page at 1400 × 1600 collecting script
// errors, and the report: `seen` as JSON on stdout, with the failure and exit code 1 when the
// check throws.
import { chromium } from "playwright-core";

export async function check(seen, body) {
  const browser = await chromium.launch({
    executablePath: process.env.PSONN_CHROMIUM || "/usr/bin/chromium",
    args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  });
  try {
    const page = await browser.newPage({ viewport: { width: 1400, height: 1600 } });
    const errors = [];
    page.on("pageerror", (e) => errors.push(String(e)));
    await body(page);
    seen.errors = errors;
    console.log(JSON.stringify(seen));
  } catch (e) {
    console.log(JSON.stringify(Object.assign(seen, { failure: String(e) })));
    process.exitCode = 1;
  } finally {
    await browser.close();
  }
}
