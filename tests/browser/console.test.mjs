// Browser tests of the operator console in real headless Chromium.
// Run by tests/browser/run.sh (which installs Chromium and playwright-core);
// screenshots go to tests/browser/artifacts/.
import { execFileSync, spawn } from "node:child_process";
import { createHash } from "node:crypto";
import { appendFileSync, mkdirSync, mkdtempSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import assert from "node:assert/strict";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const repo = join(here, "..", "..");
const artifacts = join(here, "artifacts");
mkdirSync(artifacts, { recursive: true });
const binary = process.env.ILC_CONSOLE_BIN || join(repo, "target", "debug", "ilc-console");
const OPERATOR = "browser-operator-token";
const VIEWER = "browser-viewer-token";

function startServer(pacing, extraArgs = []) {
  const data = mkdtempSync(join(tmpdir(), "ilc-browser-"));
  const child = spawn(binary, ["serve", "--bind", "127.0.0.1:0", "--data-dir", data, "--pacing", pacing, ...extraArgs], {
    cwd: repo,
    env: { ...process.env, ILC_OPERATOR_TOKEN: OPERATOR, ILC_VIEWER_TOKEN: VIEWER },
    stdio: ["ignore", "pipe", "pipe"],
  });
  return new Promise((resolve, reject) => {
    let out = "";
    child.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/listening on (http:\/\/[^\s/]+)/);
      if (m) resolve({ url: m[1], child });
    });
    child.stderr.on("data", (d) => process.stderr.write(d));
    child.on("exit", (code) => reject(new Error(`server exited (${code}): ${out}`)));
  });
}

async function browserPage(browser, url, token) {
  const context = await browser.newContext({ viewport: { width: 1400, height: 1000 } });
  const page = await context.newPage();
  page.on("pageerror", (e) => { throw e; });
  await page.goto(url);
  await page.fill("#token", token);
  await page.click("#login-btn");
  await page.waitForSelector("#app:not([hidden])");
  return page;
}

const text = (page, sel) => page.textContent(sel);
let failures = 0;
async function test(name, fn) {
  try {
    await fn();
    console.log(`ok - ${name}`);
  } catch (e) {
    failures++;
    console.log(`not ok - ${name}\n  ${e.stack}`);
  }
}

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"],
});
const fast = await startServer("fast");
const slow = await startServer("realtime");
// A console whose operator's name is markup: it must show as text, never run.
const HOSTILE_NAME = `<img src=x onerror="window.__xss=1">`;
const HOSTILE_TOKEN = "browser-hostile-operator-token";
const robotDir = mkdtempSync(join(tmpdir(), "ilc-robot-"));
execFileSync(binary, ["init", robotDir]);
appendFileSync(join(robotDir, "robot.toml"), `\n[[server.tokens]]\nname = '${HOSTILE_NAME}'\nrole = "operator"\nsha256 = "${createHash("sha256").update(HOSTILE_TOKEN).digest("hex")}"\n`);
const hostile = await startServer("fast", ["--config", join(robotDir, "robot.toml")]);

try {
  await test("an operator runs a session to convergence by plan, preview and approve while a viewer watches", async () => {
    const op = await browserPage(browser, fast.url, OPERATOR);
    assert.match(await text(op, "#role-badge"), /OPERATOR/);
    await op.click("#take");
    await op.waitForFunction(() => document.querySelector("#holder").textContent.includes("operator"));
    await op.selectOption("#task", "glass");
    await op.selectOption("#law", "secant");
    await op.fill("#gamma", "1");
    await op.click("#new-session button[type=submit]");
    await op.waitForFunction(() => document.querySelector("#session-title").textContent.startsWith("Session"));

    const viewer = await browserPage(browser, fast.url, VIEWER);
    assert.match(await text(viewer, "#role-badge"), /VIEWER/);
    await viewer.click("#sessions li");
    await viewer.waitForFunction(() => document.querySelector("#session-title").textContent.startsWith("Session"));
    const enabled = await viewer.$$eval("[data-op], #new-session input, #new-session select, .controls input", (els) => els.filter((e) => !e.disabled).map((e) => e.id || e.className));
    assert.deepEqual(enabled, [], "every control is disabled for a viewer");
    assert.equal(await viewer.isEnabled("#estop"), true, "the emergency stop stays available to viewers");

    for (let trial = 1; trial <= 12; trial++) {
      await op.waitForSelector("#plan:not([disabled])");
      await op.click("#plan");
      await op.waitForSelector("#preview:not([hidden])");
      assert.match(await text(op, "#p-trial"), new RegExp(`^${trial}$`));
      assert.ok((await op.$$("#p-joints tbody tr")).length === 15, "the preview lists every joint");
      if (trial === 1) await op.screenshot({ path: join(artifacts, "operator-preview.png"), fullPage: true });
      await op.click("#approve");
      await op.waitForFunction((n) => document.querySelectorAll("#trials tbody tr").length >= n, trial, { timeout: 60000 });
      await viewer.waitForFunction((n) => document.querySelector("#live-status").textContent.includes(`trial ${n}`), trial, { timeout: 60000 });
      const st = await text(op, "#session-state");
      if (st.includes("converged")) break;
    }
    assert.match(await text(op, "#session-state"), /converged/);
    await viewer.waitForFunction(() => document.querySelectorAll("#trials tbody tr").length > 1);
    assert.ok(await viewer.evaluate(() => document.querySelector("#convergence").naturalWidth > 0), "the convergence plot is shown");
    await op.screenshot({ path: join(artifacts, "operator-converged.png"), fullPage: true });
    await viewer.screenshot({ path: join(artifacts, "viewer.png"), fullPage: true });

    // A past trial's plots open from the table.
    await viewer.click("#trials tbody tr:nth-child(2)");
    await viewer.waitForFunction(() => document.querySelector("#tp-errors").naturalWidth > 0, null, { timeout: 30000 });

    // The exported report opens offline and shows its plots and trial table.
    const html = await op.evaluate(async () => {
      const r = await fetch(`/api/sessions/1/report.html`, { headers: { Authorization: "Bearer " + sessionStorage.getItem("ilc-token") } });
      return r.text();
    });
    writeFileSync(join(artifacts, "report.html"), html);
    const report = await (await browser.newContext({ offline: true })).newPage();
    await report.setContent(html);
    await report.waitForFunction(() => [...document.images].every((i) => i.complete && i.naturalWidth > 0));
    assert.equal(await report.$$eval("img", (imgs) => imgs.length), 5);
    assert.ok((await report.$$("#trials tbody tr")).length >= 2);
    await report.screenshot({ path: join(artifacts, "report.png"), fullPage: true });
  });

  await test("a bad γ typed in is refused with a visible message", async () => {
    const op = await browserPage(browser, fast.url, OPERATOR);
    await op.waitForSelector("#new-session button[type=submit]:not([disabled])");
    await op.fill("#gamma", "1.5");
    await op.click("#new-session button[type=submit]");
    await op.waitForSelector("#message:not([hidden])");
    assert.match(await text(op, "#message"), /out of range/);
    await op.screenshot({ path: join(artifacts, "bad-gamma.png") });
    const sessions = await op.$$("#sessions li");
    assert.equal(sessions.length, 1, "no session was created");
  });

  await test("the emergency stop during a trial stops it and keeps its data", async () => {
    const op = await browserPage(browser, slow.url, OPERATOR);
    await op.click("#take");
    await op.waitForFunction(() => document.querySelector("#holder").textContent.includes("operator"));
    await op.click("#new-session button[type=submit]");
    await op.waitForSelector("#plan:not([disabled])");
    await op.click("#plan");
    await op.waitForSelector("#approve:not([disabled])");
    await op.click("#approve");
    await op.waitForFunction(() => /sample \d+/.test(document.querySelector("#live-status").textContent), null, { timeout: 30000 });
    await op.click("#estop");
    await op.waitForSelector("#estop-latched:not([hidden])");
    await op.waitForFunction(() => document.querySelector("#trials tbody tr")?.textContent.includes("aborted"), null, { timeout: 30000 });
    await op.screenshot({ path: join(artifacts, "estop.png"), fullPage: true });
    assert.match(await text(op, "#live-status"), /aborted/);
  });
  await test("server strings are shown as text: an operator named like markup runs no script", async () => {
    const op = await browserPage(browser, hostile.url, HOSTILE_TOKEN);
    await op.click("#take");
    await op.waitForFunction((n) => document.querySelector("#holder").textContent.includes(n), HOSTILE_NAME);
    await op.click("#new-session button[type=submit]");
    await op.waitForSelector("#plan:not([disabled])");
    await op.click("#plan");
    await op.waitForSelector("#approve:not([disabled])");
    await op.click("#approve");
    await op.waitForFunction(() => document.querySelectorAll("#trials tbody tr").length >= 1, null, { timeout: 60000 });
    const cell = await op.$eval("#trials tbody tr td:last-child", (td) => ({ text: td.textContent, imgs: td.querySelectorAll("img").length }));
    assert.equal(cell.text, HOSTILE_NAME, "the approver's name is shown literally");
    assert.equal(cell.imgs, 0, "no element was made from it");
    assert.equal(await op.evaluate(() => window.__xss), undefined, "no script ran");
    assert.equal(await op.evaluate(() => document.querySelectorAll("img[src=x]").length), 0);
    await op.screenshot({ path: join(artifacts, "markup-name.png"), fullPage: true });
  });

  await test("an operator captures held poses for mocap registration and is told why they do not register yet", async () => {
    const op = await browserPage(browser, hostile.url, HOSTILE_TOKEN);
    // This operator may hold control already (the test before): take it if not.
    await op.waitForFunction(() => document.querySelector("#holder").textContent !== "");
    if (await op.isEnabled("#take")) await op.click("#take");
    await op.waitForFunction((n) => document.querySelector("#holder").textContent.includes(n), HOSTILE_NAME);
    await op.click("#registration summary");
    await op.waitForFunction(() => /\d+ poses/.test(document.querySelector("#reg-status").textContent));
    const before = Number((await text(op, "#reg-status")).match(/(\d+) poses/)[1]);
    await op.click("#reg-capture");
    await op.waitForFunction((n) => document.querySelector("#reg-status").textContent.startsWith(`${n + 1} poses`), before);
    // One held pose (the robot holds where it is) cannot determine a registration.
    assert.match(await text(op, "#reg-status"), /at least 3 held poses|too few axes/);
    assert.equal(await op.isHidden("#reg-toml"), true);
    await op.screenshot({ path: join(artifacts, "registration.png"), fullPage: true });
    await op.click("#reg-clear");
    await op.waitForFunction(() => document.querySelector("#reg-status").textContent.startsWith("0 poses"));
  });

  await test("pages carry a CSP without inline script, and the WebSocket uses a ticket", async () => {
    const r = await fetch(fast.url + "/");
    const csp = r.headers.get("content-security-policy");
    assert.match(csp, /script-src 'self'/);
    assert.doesNotMatch(csp, /unsafe-inline/);
    assert.match(csp, /frame-ancestors 'none'/);
    assert.equal(r.headers.get("x-content-type-options"), "nosniff");
    assert.equal(r.headers.get("referrer-policy"), "no-referrer");
    const html = await r.text();
    assert.doesNotMatch(html, /<script>(?!\s*<\/script>)/, "no inline script");
    const context = await browser.newContext({ viewport: { width: 1400, height: 1000 } });
    const op = await context.newPage();
    const urls = [];
    op.on("websocket", (ws) => urls.push(ws.url()));
    await op.goto(fast.url);
    await op.fill("#token", OPERATOR);
    await op.click("#login-btn");
    await op.waitForFunction(() => document.querySelector("#conn").textContent === "connected");
    assert.ok(urls.length >= 1 && urls.every((u) => u.includes("ticket=") && !u.includes(OPERATOR)), urls.join(" "));
  });
} finally {
  await browser.close();
  fast.child.kill();
  slow.child.kill();
  hostile.child.kill();
}
if (failures) {
  console.log(`${failures} browser test(s) failed`);
  process.exit(1);
}
console.log("all browser tests passed");
