// Opens the status page of a service that needs a token, without one in the page's address:
// the page must say at once that it needs the token, not show an empty list first.
// Usage: node token-page.mjs URL
import { check } from "./check.mjs";

const url = process.argv[2];
const seen = {};
await check(seen, async (page) => {
  const t = Date.now();
  await page.goto(url);
  await page.waitForFunction(() => /needs its token/.test(document.getElementById("error")?.textContent || ""),
    null, { timeout: 3000 });
  seen.ms = Date.now() - t;
  seen.error = await page.textContent("#error");
});
