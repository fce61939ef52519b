// Opens psonn serve's status page in Debian's chromium and checks what a person would see:
// the finished job's row and curve, and the running job's progress moving without a reload
// (the page's own refresh is every 5 s; a change within 4 s of loading comes from its events).
// Usage: node status-page.mjs URL FINISHED_ID RUNNING_ID
import { chromium } from "playwright-core";

const [url, finished, running] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: process.env.PSONN_CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
try {
  const page = await browser.newPage();
  await page.goto(url);
  const loaded = Date.now();
  await page.waitForSelector(`#job-${running}[data-state="running"]`, { timeout: 2000 });
  const before = await page.textContent(`#job-${running} .steps`);
  await page.waitForFunction(
    ([id, text]) => document.querySelector(`#job-${id} .steps`).textContent !== text,
    [running, before],
    { timeout: Math.max(500, 4000 - (Date.now() - loaded)) },
  );
  const after = await page.textContent(`#job-${running} .steps`);
  await page.waitForSelector(`#job-${finished}[data-state="finished"]`, { timeout: 5000 });
  await page.waitForSelector(`#curve-${finished} svg`, { timeout: 5000 });
  const finishedSteps = await page.textContent(`#job-${finished} .steps`);
  const health = await page.textContent("#health");
  console.log(JSON.stringify({ before, after, finishedSteps, health }));
} finally {
  await browser.close();
}
