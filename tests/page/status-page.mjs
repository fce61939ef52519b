// Opens psonn serve's status page in Debian's chromium and checks what a person would see and
// do: the list newest first with a curve per row, the running job's progress moving without a
// reload (the page's own poll is every 5 s; a change within 4 s of loading comes from its
// events), filters, a job's view (readable ticks, a summary, pictures, a sweep's grid, one curve
// per SCARA joint), cancelling, and comparing two runs.
// Usage: node status-page.mjs URL JOBS_JSON   (JOBS_JSON: {"train":…, "bp":…, "sweep":…,
// "scara":…, "running":…})
import { check } from "./check.mjs";

const [url, ids] = [process.argv[2], JSON.parse(process.argv[3])];
const seen = {};
await check(seen, async (page) => {
  await page.goto(url);
  const loaded = Date.now();
  // A log axis over less than a decade (a press tune's error, 1.34 to 1.47 padded) is labelled.
  seen.narrowLogTicks = await page.evaluate(() =>
    logTicks(1.34 / 1.25, 1.47 * 1.25).filter((t) => t.label).map((t) => t.label));
  const running = ids.running;
  await page.waitForSelector(`#job-${running}[data-state="running"]`, { timeout: 3000 });
  const before = await page.textContent(`#job-${running} .steps`);
  await page.waitForFunction(
    ([id, text]) => document.querySelector(`#job-${id} .steps`)?.textContent !== text,
    [running, before],
    { timeout: Math.max(500, 4000 - (Date.now() - loaded)) },
  );
  seen.before = before;
  seen.after = await page.textContent(`#job-${running} .steps`);
  await page.waitForSelector(`#curve-${ids.train} svg polyline`, { timeout: 5000 });
  seen.trainSteps = await page.textContent(`#job-${ids.train} .steps`);
  seen.rowOrder = await page.$$eval("#jobs tr", (rows) => rows.map((r) => Number(r.id.slice(4))));
  seen.health = await page.textContent("#health");

  await page.selectOption("#filter-kind", "sweep");
  seen.sweepRows = await page.$$eval("#jobs tr", (rows) => rows.map((r) => Number(r.id.slice(4))));
  await page.selectOption("#filter-kind", "");

  // Compare the two finished training runs.
  await tick(page, `#job-${ids.train} input[type=checkbox]`);
  await tick(page, `#job-${ids.bp} input[type=checkbox]`);
  await page.click("#compare");
  await page.waitForSelector("#compare-chart svg polyline.series", { timeout: 5000 });
  seen.compared = await page.$$eval("#compare-chart svg polyline.series", (l) => l.length);
  seen.compareLegend = await page.$$eval("#compare-chart .legend text", (t) => t.map((x) => x.textContent));

  // A finished training's view: its curve with readable ticks, and its summary.
  await page.goto(url + `#/jobs/${ids.train}`);
  await page.waitForSelector(`#job-chart[data-job="${ids.train}"] svg polyline.series`, { timeout: 5000 });
  await page.waitForSelector("#summary table", { timeout: 5000 });
  seen.trainTicks = await page.$$eval("#job-chart svg > text", (t) => t.map((x) => x.textContent));
  seen.summary = await page.textContent("#summary");

  // A sweep: the grid of its cells and its pictures.
  await page.goto(url + `#/jobs/${ids.sweep}`);
  await page.waitForSelector(`#job-grid[data-job="${ids.sweep}"] svg rect.cell`, { timeout: 5000 });
  seen.gridCells = await page.$$eval("#job-grid svg rect.cell", (c) => c.length);
  await page.waitForSelector("#pictures img", { timeout: 5000 });
  seen.sweepPictures = await page.$$eval("#pictures img", (i) => i.map((x) => x.alt));
  seen.widest = {};
  await page.waitForSelector("#summary table", { timeout: 5000 });
  seen.widest.sweep = await page.evaluate(() => document.querySelector("#summary").scrollWidth);

  // A SCARA tune of both joints: one curve each.
  await page.goto(url + `#/jobs/${ids.scara}`);
  await page.waitForSelector(`#job-chart[data-job="${ids.scara}"] svg polyline.series`, { timeout: 5000 });
  seen.scaraLegend = await page.$$eval("#job-chart .legend text", (t) => t.map((x) => x.textContent));
  await page.waitForSelector("#summary table", { timeout: 5000 });
  seen.widest.scara = await page.evaluate(() => document.querySelector("#summary").scrollWidth);
  seen.window = await page.evaluate(() => document.documentElement.clientWidth);

  // Cancel the running job from its view.
  await page.goto(url + `#/jobs/${running}`);
  await page.waitForSelector("#cancel", { timeout: 5000 });
  await page.click("#cancel");
  await page.waitForSelector('#job-state[data-state="cancelled"]', { timeout: 15000 });
  seen.cancelled = true;
});

// Ticks a job's compare box. The list re-renders on every event and after a filter change, so a
// click can land on a row just replaced; the selection lives in the page's state, not in the
// element, and a second click on the new row is what a user would do.
async function tick(page, selector) {
  for (let tries = 1; ; tries++) {
    try {
      await page.waitForSelector(`${selector}:not([disabled])`, { timeout: 5000 });
      await page.check(selector, { timeout: 2000 });
      return;
    } catch (e) {
      if (tries >= 3) throw e;
    }
  }
}
