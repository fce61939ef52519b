// Opens psonn serve's status page with many unfinished jobs and checks that the page still
// loads everything at once (one event stream, not one connection a job: a browser allows six a
// host): the page's own requests answer, and every view (a job's, the list) loads (best of three
// rounds); and that a finished tune's curve is drawn from its whole history as steps.
// Usage: node many-jobs.mjs URL JOBS_JSON SCREENSHOT   (JOBS_JSON: {"unfinished": [ids…],
// "running": id, "tune": id, "train": id})
import { check } from "./check.mjs";

const [url, ids, screenshot] = [process.argv[2], JSON.parse(process.argv[3]), process.argv[4]];
const seen = { views: {} };
await check(seen, async (page) => {
  let t = Date.now();
  await page.goto(url);
  seen.gotoMs = Date.now() - t;
  await page.waitForFunction((n) => document.querySelectorAll("#jobs tr").length >= n,
    Math.min(25, ids.unfinished.length + 2), { timeout: 15000 });
  seen.firstLoadMs = Date.now() - t;
  // What the page's own script can still reach while it follows every unfinished job.
  seen.healthMs = await page.evaluate(async () => {
    const t0 = performance.now();
    await fetch("/v1/health");
    return performance.now() - t0;
  });
  const rows = Math.min(25, ids.unfinished.length + 2);
  const views = [
    ["tune", `#/jobs/${ids.tune}`, `#job-chart[data-job="${ids.tune}"] svg polyline.series`],
    ["train", `#/jobs/${ids.train}`, "#summary table"],
    ["running", `#/jobs/${ids.running}`, `#job-state[data-state="running"]`],
    ["queued", `#/jobs/${ids.unfinished[ids.unfinished.length - 1]}`, `#job-state[data-state="queued"]`],
    ["list", "#/", null],
  ];
  // Each view is opened in three rounds and its best time kept: a slow page is slow every
  // time, while a single try on a shared 2-core machine also measures whatever else ran then.
  // Every try is kept in the report.
  seen.tries = {};
  for (let round = 0; round < 3; round++) {
    for (const [name, hash, ready] of views) {
      t = Date.now();
      await page.goto(url + hash);
      if (ready) await page.waitForSelector(ready, { timeout: 5000 });
      else await page.waitForFunction((n) => document.querySelectorAll("#jobs tr").length >= n, rows, { timeout: 5000 });
      const ms = Date.now() - t;
      (seen.tries[name] ||= []).push(ms);
      seen.views[name] = Math.min(seen.views[name] ?? Infinity, ms);
    }
  }
  // The tune's curve: every segment horizontal or vertical (a best so far held between
  // iterations), none a slope between two reports.
  await page.goto(url + `#/jobs/${ids.tune}`);
  await page.waitForSelector(`#job-chart[data-job="${ids.tune}"] svg polyline.series`, { timeout: 5000 });
  seen.tuneSegments = await page.$$eval(`#job-chart polyline.series`, (lines) => lines.map((l) => {
    const p = l.getAttribute("points").trim().split(/\s+/).map((xy) => xy.split(",").map(Number));
    let sloped = 0;
    for (let k = 1; k < p.length; k++) if (p[k][0] !== p[k - 1][0] && p[k][1] !== p[k - 1][1]) sloped++;
    return { points: p.length, sloped };
  }));
  await page.screenshot({ path: screenshot });
});
