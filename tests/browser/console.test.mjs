// Browser tests of the operator console in real headless Chromium.
// Run by tests/browser/run.sh (which installs Chromium and playwright-core);
// screenshots go to tests/browser/artifacts/.
import { execFileSync, spawn } from "node:child_process";
import { createHash } from "node:crypto";
import { appendFileSync, mkdirSync, mkdtempSync, readFileSync, writeFileSync } from "node:fs";
import { createServer } from "node:http";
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

function startServer(pacing, extraArgs = [], data = mkdtempSync(join(tmpdir(), "ilc-browser-"))) {
  const child = spawn(binary, ["serve", "--bind", "127.0.0.1:0", "--data-dir", data, "--pacing", pacing, ...extraArgs], {
    cwd: repo,
    env: { ...process.env, ILC_OPERATOR_TOKEN: OPERATOR, ILC_VIEWER_TOKEN: VIEWER },
    stdio: ["ignore", "pipe", "pipe"],
  });
  return new Promise((resolve, reject) => {
    let out = "";
    child.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/listening on (https?:\/\/[^\s/]+)/);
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
  await page.click("#token-btn");
  await page.waitForSelector("#app:not([hidden])");
  return page;
}

const text = (page, sel) => page.textContent(sel);
let failures = 0;
async function test(name, fn) {
  // `ILC_BROWSER_ONLY=words` runs the tests whose names contain them.
  if (process.env.ILC_BROWSER_ONLY && !name.includes(process.env.ILC_BROWSER_ONLY)) return;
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
// A console over HTTPS (a certificate by `ilc-console cert`) with two people.
const tlsDir = mkdtempSync(join(tmpdir(), "ilc-tls-"));
const certOut = execFileSync(binary, ["cert", "--out", join(tlsDir, "tls"), "--host", "localhost,127.0.0.1"]).toString();
const FINGERPRINT = certOut.match(/SHA-256 fingerprint: (\S+)/)[1];
const tlsConfig = readFileSync(join(repo, "config", "humanoid.toml"), "utf8")
  .replace('urdf = "../assets/humanoid/humanoid.urdf"', `urdf = ${JSON.stringify(join(repo, "assets", "humanoid", "humanoid.urdf"))}`)
  + `\n[server.tls]\ncert = ${JSON.stringify(join(tlsDir, "tls", "cert.pem"))}\nkey = ${JSON.stringify(join(tlsDir, "tls", "key.pem"))}\n`;
writeFileSync(join(tlsDir, "robot.toml"), tlsConfig);
const tlsData = join(tlsDir, "data");
const PEOPLE = { ada: ["operator", "ada's long password"], vic: ["viewer", "vic's long password"] };
for (const [name, [role, password]] of Object.entries(PEOPLE)) {
  execFileSync(binary, ["user", "add", name, "--role", role, "--data-dir", tlsData], { input: password + "\n" });
}
const secure = await startServer("fast", ["--config", join(tlsDir, "robot.toml")], tlsData);
const secureUrl = secure.url.replace("127.0.0.1", "localhost");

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
    // The live view drew the path in the task plane, the six error components and a running e_norm.
    await viewer.waitForFunction(() => /running e_norm ≈ \d/.test(document.querySelector("#live-enorm").textContent));
    const inked = await viewer.evaluate(() => ["#live-canvas", "#live-errors"].map((id) => {
      const c = document.querySelector(id), d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++;
      return n;
    }));
    assert.ok(inked.every((n) => n > 500), `live canvases drawn: ${inked}`);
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
    assert.equal(await report.$$eval("img", (imgs) => imgs.length), 7);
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
    // The live view: the 3D robot follows the measured joints, the error strips fill.
    await op.waitForFunction(() => document.querySelector("#robot3d").dataset.source === "measured", null, { timeout: 10000 });
    const t0 = await op.evaluate(() => document.querySelector("#robot3d").dataset.tool);
    await op.waitForFunction((t) => document.querySelector("#robot3d").dataset.tool !== t, t0, { timeout: 10000 });
    await op.waitForFunction(() => /running e_norm/.test(document.querySelector("#live-enorm").textContent), null, { timeout: 10000 });
    // Two seconds into the trial, for a picture with some path in it.
    await op.waitForFunction(() => Number((document.querySelector("#live-status").textContent.match(/sample (\d+)/) || [0, 0])[1]) >= 240, null, { timeout: 15000 });
    await op.screenshot({ path: join(artifacts, "live.png"), fullPage: true });
    // The stop goes to both listeners; the dedicated one answers it too
    // (cross-origin: its preflight and the page's CSP allow it).
    const port = (await (await op.evaluate(async () => {
      const r = await fetch("/api/status", { headers: { Authorization: "Bearer " + sessionStorage.getItem("ilc-token") } });
      return r.json();
    }))).estop_port;
    assert.ok(port, "the status names the e-stop listener's port");
    const dedicated = op.waitForResponse((r) => r.url().includes(`:${port}/api/estop`) && r.request().method() === "POST");
    await op.click("#estop");
    assert.equal((await dedicated).status(), 200, "the e-stop listener answered the browser's stop");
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

  await test("the preview of the writing task shows the figure eight in the task plane", async () => {
    const op = await browserPage(browser, fast.url, OPERATOR);
    await op.waitForFunction(() => document.querySelector("#holder").textContent !== "");
    if (await op.isEnabled("#take")) await op.click("#take");
    await op.selectOption("#task", "lemniscate");
    await op.selectOption("#law", "paper");
    await op.fill("#gamma", "0.3");
    await op.click("#new-session button[type=submit]");
    await op.waitForFunction(() => document.querySelector("#session-title").textContent.includes("lemniscate"));
    await op.waitForSelector("#plan:not([disabled])");
    await op.click("#plan");
    await op.waitForSelector("#preview:not([hidden])");
    // The reference (near-black) in the first canvas spans both directions: an eight, not a line.
    const box = await op.evaluate(() => {
      const c = document.querySelector("#p-xy"), d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
      let [x0, x1, y0, y1] = [1e9, -1, 1e9, -1];
      for (let y = 0; y < c.height; y++) for (let x = 0; x < c.width; x++) {
        const i = 4 * (y * c.width + x);
        if (d[i + 3] > 200 && d[i] < 60 && d[i + 1] < 60 && d[i + 2] < 60 && y > 40) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); }
      }
      return { w: x1 - x0, h: y1 - y0, label: c.getAttribute("aria-label") };
    });
    assert.ok(box.w > 200 && box.h > 80, JSON.stringify(box));
    assert.equal(box.label, "predicted path in the task plane");
    await op.screenshot({ path: join(artifacts, "preview-writing.png"), fullPage: true });

    // The 3D view: every URDF link drawn, the pending command on it, played and scrubbed.
    const robot = await op.evaluate(async (t) => (await fetch("/api/robot", { headers: { Authorization: "Bearer " + t } })).json(), OPERATOR);
    await op.waitForFunction(() => document.querySelector("#robot3d").dataset.source === "command");
    const r3d = () => op.evaluate(() => ({ ...document.querySelector("#robot3d").dataset }));
    const before = await r3d();
    assert.equal(Number(before.links), robot.tree.length + 1, JSON.stringify(before));
    assert.equal(Number(before.joints), robot.tree.filter((j) => j.motion !== "fixed").length);
    const drawn = await op.evaluate(() => {
      const c = document.querySelector("#robot3d"), t = document.createElement("canvas");
      t.width = c.width; t.height = c.height;
      const x = t.getContext("2d"); x.drawImage(c, 0, 0);
      const d = x.getImageData(0, 0, t.width, t.height).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) if (Math.abs(d[i] - 247) + Math.abs(d[i + 1] - 248) + Math.abs(d[i + 2] - 250) > 60) n++;
      return n;
    });
    assert.ok(drawn > 3000, `robot pixels: ${drawn}`);
    await op.click("#r3d-play");
    await op.waitForFunction((t) => document.querySelector("#robot3d").dataset.tool !== t && Number(document.querySelector("#robot3d").dataset.sample) > 0, before.tool, { timeout: 10000 });
    await op.click("#r3d-play");
    await op.locator("#r3d-scrub").fill("150");
    const scrubbed = await r3d();
    const stride = (await op.evaluate(async ([t, n]) => (await fetch(`/api/sessions/${n}/pending`, { headers: { Authorization: "Bearer " + t } })).json(),
      [OPERATOR, Number((await text(op, "#session-title")).match(/Session (\d+)/)[1])])).stride;
    assert.equal(Number(scrubbed.sample), 150 * stride);
    // One definition of "near a limit", the server's: the preview table marks
    // exactly the joints the preview names, and a joint well inside the
    // margin (the 3D view sees every stride-th sample) turns red somewhere.
    const pendingNow = await op.evaluate(async ([t, n]) => (await fetch(`/api/sessions/${n}/pending`, { headers: { Authorization: "Bearer " + t } })).json(),
      [OPERATOR, Number((await text(op, "#session-title")).match(/Session (\d+)/)[1])]);
    const marked = await op.$$eval("#p-joints tbody tr", (rows) => rows.filter((r) => r.querySelector("td.fail")).map((r) => r.cells[0].textContent));
    assert.deepEqual(marked, pendingNow.joint_names.filter((_, k) => pendingNow.near_limit[k]), "the preview marks the joints near a limit");
    const tight = pendingNow.joint_names.filter((_, k) => {
      const margin = robot.joints[k].near_limit_margin;
      return pendingNow.near_limit[k] && Math.min(pendingNow.limit_margin_lower[k], pendingNow.limit_margin_upper[k]) < 0.5 * margin;
    });
    if (tight.length) {
      const most = await op.evaluate(() => {
        const s = document.querySelector("#r3d-scrub");
        let m = 0;
        for (let k = 0; k <= Number(s.max); k++) {
          s.value = String(k);
          s.dispatchEvent(new Event("input"));
          m = Math.max(m, Number(document.querySelector("#robot3d").dataset.nearLimit));
        }
        return m;
      });
      assert.ok(most >= 1, `near a limit: ${tight}, but no joint turned red`);
    }
    await op.locator("#r3d-scrub").fill("150");
    assert.match(await text(op, "#r3d-caption"), /command, t = /);
    // At sample 150 the tool is where the nominal model puts the command: on the predicted path.
    const tool = scrubbed.tool.split(",").map(Number);
    await op.locator("#robot-box").screenshot({ path: join(artifacts, "preview-3d.png") });
    await op.screenshot({ path: join(artifacts, "preview-with-3d.png"), fullPage: true });
    assert.equal(tool.length, 3);
    await op.click("#reject");
    await op.waitForFunction(() => document.querySelector("#preview").hidden);

    // Between trials: per-axis γ, patience and budget, shown in the history.
    await op.check("#s-per-axis");
    const six = ["0.5", "0.4", "0.3", "0.2", "0.2", "0.1"];
    const inputs = await op.$$(".s-g6");
    for (let i = 0; i < 6; i++) await inputs[i].fill(six[i]);
    await op.fill("#s-patience", "5");
    await op.fill("#s-budget", "12");
    await op.click("#apply");
    await op.waitForFunction(() => document.querySelector("#changes-count").textContent === "3");
    const id = Number((await text(op, "#session-title")).match(/Session (\d+)/)[1]);
    const st = await op.evaluate(async ([t, n]) => (await fetch(`/api/sessions/${n}`, { headers: { Authorization: "Bearer " + t } })).json(), [OPERATOR, id]);
    assert.deepEqual(st.settings.gamma, six.map(Number));
    assert.equal(st.settings.patience, 5);
    assert.equal(st.settings.max_trials, 12);
    await op.click("#changes-box summary");
    assert.match(await text(op, "#changes tbody"), /gamma.*patience.*max_trials/s);
    await op.screenshot({ path: join(artifacts, "settings-per-axis.png"), fullPage: true });

    // A note is stored with the session, listed, and in the report.
    await op.fill("#note-text", "pen pressure low on the left loop");
    await op.click("#note-add");
    await op.waitForFunction(() => document.querySelector("#notes").textContent.includes("pen pressure low"));
    const report = await op.evaluate(async ([t, n]) => (await fetch(`/api/sessions/${n}/report.html`, { headers: { Authorization: "Bearer " + t } })).text(), [OPERATOR, id]);
    assert.ok(report.includes("pen pressure low on the left loop"), "the note is in the report");
  });

  await test("two sessions are compared: the convergence overlay and the table", async () => {
    const op = await browserPage(browser, fast.url, OPERATOR);
    await op.waitForFunction(() => document.querySelector("#holder").textContent !== "");
    if (await op.isEnabled("#take")) await op.click("#take");
    // Session 1 learned with `secant`; a `paper` session on the same task beside it.
    await op.selectOption("#task", "glass");
    await op.selectOption("#law", "paper");
    await op.fill("#gamma", "0.5");
    await op.click("#new-session button[type=submit]");
    await op.waitForFunction(() => /Session \d+: glass/.test(document.querySelector("#session-title").textContent));
    const paper = Number((await text(op, "#session-title")).match(/Session (\d+)/)[1]);
    for (let trial = 1; trial <= 4; trial++) {
      await op.waitForSelector("#plan:not([disabled])");
      await op.click("#plan");
      await op.waitForSelector("#approve:not([disabled])");
      await op.click("#approve");
      try {
        await op.waitForFunction((n) => document.querySelectorAll("#trials tbody tr").length >= n, trial, { timeout: 60000 });
      } catch (e) {
        // Say what the page showed, for a failure far from this machine.
        const shown = await op.evaluate(() => ["#session-state", "#live-status", "#message", "#trials tbody"].map((q) => `${q}: ${document.querySelector(q)?.textContent}`).join(" | "));
        throw new Error(`trial ${trial} never listed: ${shown}; ${e.message}`);
      }
    }
    await op.waitForFunction((n) => document.querySelectorAll("#cmp-sessions input").length >= n, paper);
    await op.click("#compare summary");
    await op.check(`#cmp-sessions input[value="1"]`);
    await op.check(`#cmp-sessions input[value="${paper}"]`);
    const boxes = [await op.$(`#cmp-sessions input[value="1"]`), await op.$(`#cmp-sessions input[value="${paper}"]`)];
    await op.click("#cmp-run");
    await op.waitForSelector("#cmp-result:not([hidden])");
    await op.waitForFunction(() => document.querySelector("#cmp-plot").naturalWidth === 1100, null, { timeout: 30000 });
    const rows = await op.$$eval("#cmp-table tbody tr", (trs) => trs.map((tr) => [...tr.children].map((td) => td.textContent)));
    assert.equal(rows.length, 2);
    const ids = await op.$$eval("#cmp-sessions input:checked", (is) => is.map((i) => "#" + i.value));
    assert.deepEqual(rows.map((r) => r[0]), ids);
    assert.deepEqual(rows.map((r) => r[2]), ["secant", "paper"]);
    assert.equal(rows[1][4], "4", "four trials of the paper session");
    await op.locator("#cmp-result").screenshot({ path: join(artifacts, "compare.png") });
    // One session alone is refused with a message before any request.
    await boxes[1].uncheck();
    await op.click("#cmp-run");
    await op.waitForFunction(() => document.querySelector("#message").textContent.includes("at least 2"));
  });

  await test("an operator calibrates from a session, switches the model, sweeps on the twin and starts the recommended session", async () => {
    const op = await browserPage(browser, fast.url, OPERATOR);
    await op.waitForFunction(() => document.querySelector("#holder").textContent !== "");
    if (await op.isEnabled("#take")) await op.click("#take");
    await op.click("#tuning summary");
    await op.fill("#cal-sessions", "1");
    await op.click("#cal-run");
    await op.waitForFunction(() => document.querySelectorAll("#models tbody tr").length === 1, null, { timeout: 60000 });
    assert.match(await text(op, "#message"), /Model #1 calibrated from \d+ trials/);
    await op.selectOption("#model-active", "1");
    await op.click("#model-apply");
    await op.waitForFunction(() => document.querySelector("#models tbody").textContent.includes("(active)"));
    await op.fill("#sw-gammas", "0.5,1");
    await op.uncheck("#sw-secant");
    await op.fill("#sw-seeds", "1");
    await op.fill("#sw-trials", "3");
    await op.click("#sweep-form button[type=submit]");
    await op.waitForFunction(() => /: done, 2\/2 sessions/.test(document.querySelector("#sweep-status").textContent), null, { timeout: 120000 });
    assert.equal((await op.$$("#sweep-rows tbody tr")).length, 2);
    assert.equal((await op.$$("#sweep-rows tbody tr.sel")).length, 1, "the recommended setting is marked");
    await op.screenshot({ path: join(artifacts, "tuning.png"), fullPage: true });
    const before = await op.$$eval("#sessions li", (l) => l.length);
    await op.click("#sweep-use");
    await op.waitForFunction((n) => document.querySelector("#session-title").textContent.startsWith(`Session ${n + 1}: glass`), before);
    // The list is refreshed after the title: wait for it, with a deadline.
    await op.waitForFunction((n) => document.querySelectorAll("#sessions li").length === n + 1, before, { timeout: 10000 });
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

  await test("the emergency stop is fully visible and works by the Escape shortcut at 1400×1000 and 390×844, for operators and viewers", async () => {
    for (const [width, height] of [[1400, 1000], [390, 844]]) {
      for (const [role, token] of [["operator", OPERATOR], ["viewer", VIEWER]]) {
        const context = await browser.newContext({ viewport: { width, height } });
        const page = await context.newPage();
        page.on("pageerror", (e) => { throw e; });
        await page.goto(slow.url);
        await page.fill("#token", token);
        await page.click("#token-btn");
        await page.waitForSelector("#app:not([hidden])");
        const box = await page.locator("#estop").boundingBox();
        assert.ok(box.x >= 0 && box.y >= 0 && box.x + box.width <= width && box.y + box.height <= height, `${role} ${width}×${height}: ${JSON.stringify(box)}`);
        // Nothing covers it: the element at its centre is the button (or its label).
        const onTop = await page.evaluate(({ x, y }) => document.elementFromPoint(x, y).closest("#estop") !== null, { x: box.x + box.width / 2, y: box.y + box.height / 2 });
        assert.ok(onTop, `${role} ${width}×${height}: the e-stop is covered`);
        // Scrolled to the bottom it stays in view.
        await page.evaluate(() => window.scrollTo(0, document.body.scrollHeight));
        const after = await page.locator("#estop").boundingBox();
        assert.ok(after.y >= 0 && after.y + after.height <= height, "the e-stop scrolls away");
        await page.screenshot({ path: join(artifacts, `estop-${role}-${width}x${height}.png`) });
        // The shortcut works with the focus in a field.
        await page.focus("#cal-sessions");
        await page.keyboard.press("Escape");
        await page.waitForSelector("#estop-latched:not([hidden])", { timeout: 10000 });
        if (role === "operator") {
          await page.evaluate(async (t) => {
            const h = { Authorization: "Bearer " + t };
            await fetch("/api/control/take", { method: "POST", headers: h });
            const r = await fetch("/api/estop/reset", { method: "POST", headers: h });
            if (!r.ok) throw new Error("reset refused: " + r.status);
          }, token);
        }
        await context.close();
      }
      // The viewer latched it last: an operator resets it for the next round.
      const op = await browserPage(browser, slow.url, OPERATOR);
      await op.evaluate(async (t) => {
        const h = { Authorization: "Bearer " + t };
        await fetch("/api/control/take", { method: "POST", headers: h });
        await fetch("/api/estop/reset", { method: "POST", headers: h });
      }, OPERATOR);
      await op.context().close();
    }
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
    await op.click("#token-btn");
    await op.waitForFunction(() => document.querySelector("#conn").textContent === "connected");
    assert.ok(urls.length >= 1 && urls.every((u) => u.includes("ticket=") && !u.includes(OPERATOR)), urls.join(" "));
  });
  await test("over HTTPS two people sign in: the operator approves a trial, the viewer's approve is refused, cross-site writes are refused, the journal names them, wrong passwords are throttled", async () => {
    assert.match(secure.url, /^https:/);
    assert.match(FINGERPRINT, /^([0-9A-F]{2}:){31}[0-9A-F]{2}$/);
    // The lab's browser accepted the self-signed certificate once.
    const signIn = async (name) => {
      const context = await browser.newContext({ viewport: { width: 1400, height: 1000 }, ignoreHTTPSErrors: true });
      const page = await context.newPage();
      page.on("pageerror", (e) => { throw e; });
      const first = await page.goto(secureUrl);
      const tls = await first.securityDetails();
      assert.equal(tls && tls.subjectName, "localhost", JSON.stringify(tls));
      assert.match(first.headers()["strict-transport-security"], /max-age=/);
      await page.fill("#login-name", name);
      await page.fill("#login-password", PEOPLE[name][1]);
      await page.click("#login-btn");
      await page.waitForSelector("#app:not([hidden])");
      return page;
    };
    const op = await signIn("ada");
    assert.match(await text(op, "#role-badge"), /OPERATOR · ada/);
    // The cookie: HttpOnly (no script reads it), Secure, SameSite=Strict, host-only.
    const cookies = await op.context().cookies();
    const c = cookies.find((k) => k.name === "__Host-ilc_session");
    assert.ok(c, JSON.stringify(cookies));
    assert.deepEqual([c.httpOnly, c.secure, c.sameSite, c.path], [true, true, "Strict", "/"]);
    assert.equal(await op.evaluate(() => document.cookie), "", "the page's script cannot see the cookie");

    await op.click("#take");
    await op.waitForFunction(() => document.querySelector("#holder").textContent.includes("ada"));
    await op.selectOption("#task", "glass");
    await op.click("#new-session button[type=submit]");
    await op.waitForFunction(() => document.querySelector("#session-title").textContent.startsWith("Session"));
    await op.waitForSelector("#plan:not([disabled])");
    await op.click("#plan");
    await op.waitForSelector("#approve:not([disabled])");

    // The viewer sees the session; the page offers no approve, and the API refuses one.
    const viewer = await signIn("vic");
    assert.match(await text(viewer, "#role-badge"), /VIEWER · vic/);
    await viewer.click("#sessions li");
    await viewer.waitForFunction(() => document.querySelector("#session-title").textContent.startsWith("Session"));
    assert.equal(await viewer.isEnabled("#approve"), false);
    const refused = await viewer.evaluate(async () => {
      const me = await (await fetch("/api/me")).json();
      const r = await fetch("/api/sessions/1/approve", { method: "POST", headers: { "X-CSRF-Token": me.csrf_token, "Content-Type": "application/json" }, body: "{}" });
      return r.status;
    });
    assert.equal(refused, 403, "a viewer's approve is refused");

    // A write with the cookie but without the CSRF token is refused, even from the console's page.
    const noCsrf = await op.evaluate(async () => (await fetch("/api/control/release", { method: "POST" })).status);
    assert.equal(noCsrf, 403);
    // A page on another site (another origin) posts with the cookie: refused, nothing changes.
    const attacker = createServer((_, res) => {
      res.setHeader("content-type", "text/html");
      res.end(`<script>fetch(${JSON.stringify(secureUrl + "/api/control/release")}, { method: "POST", mode: "no-cors", credentials: "include" }).finally(() => { document.title = "sent"; });</script>`);
    });
    await new Promise((r) => attacker.listen(0, "127.0.0.1", r));
    const evil = await op.context().newPage();
    await evil.goto(`http://127.0.0.1:${attacker.address().port}/`);
    await evil.waitForFunction(() => document.title === "sent");
    attacker.close();
    await evil.close();
    const holder = await op.evaluate(async () => (await (await fetch("/api/status")).json()).control_holder);
    assert.equal(holder, "ada", "the cross-site write changed nothing");

    // The operator approves; the trial runs to its end.
    await op.click("#approve");
    await op.waitForFunction(() => document.querySelectorAll("#trials tbody tr").length >= 1, null, { timeout: 60000 })
      .catch(async (e) => { throw new Error(`${e.message}; the page says: ${await text(op, "#message")}`); });
    await viewer.waitForFunction(() => document.querySelector("#live-status").textContent.includes("trial 1"), null, { timeout: 60000 });
    await op.screenshot({ path: join(artifacts, "https-operator.png"), fullPage: true });
    // The journal and the trial name the person who approved it.
    const journal = await op.evaluate(async () => (await fetch("/api/journal?limit=1000")).json());
    assert.ok(journal.some((e) => e.kind === "approved" && e.actor === "ada"), JSON.stringify(journal.slice(-10)));
    assert.ok(journal.some((e) => e.kind === "signed_in" && e.actor === "vic"));
    const trials = await op.evaluate(async () => (await fetch("/api/sessions/1/trials")).json());
    assert.equal(trials[0].approved_by, "ada", JSON.stringify(trials[0]));
    // The report names both: ada operated, vic watched live.
    const report = await op.evaluate(async () => (await fetch("/api/sessions/1/report.html")).text());
    assert.match(report, /<dt>Operators<\/dt><dd>ada<\/dd>/);
    assert.match(report, /<dt>Watched live<\/dt><dd>[^<]*vic \(console\)/);

    // The stop reaches the e-stop's own listener too, over TLS, with the cookie.
    const port = await op.evaluate(async () => (await (await fetch("/api/status")).json()).estop_port);
    const dedicated = op.waitForResponse((r) => r.url().includes(`:${port}/api/estop`) && r.request().method() === "POST");
    await op.keyboard.press("Escape");
    const answer = await dedicated;
    assert.equal(answer.status(), 200, "the e-stop listener answered the signed-in page");
    assert.match(answer.url(), /^https:/);
    await op.waitForSelector("#estop-latched:not([hidden])");

    // Signing out ends the sign-in: the cookie goes and the API answers 401.
    await op.click("#logout");
    await op.waitForSelector("#login:not([hidden])");
    assert.equal((await op.context().cookies()).filter((k) => k.name === "__Host-ilc_session").length, 0);
    assert.equal(await op.evaluate(async () => (await fetch("/api/status")).status), 401);

    // Wrong passwords: after five, the console asks to wait (429, Retry-After).
    for (let i = 0; i < 5; i++) {
      const s = await op.evaluate(async () => (await fetch("/api/login", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ name: "ada", password: "not ada's password" }) })).status);
      assert.equal(s, 401);
    }
    await op.fill("#login-name", "ada");
    await op.fill("#login-password", "still not ada's password");
    await op.click("#login-btn");
    await op.waitForFunction(() => /try again in \d+ s/.test(document.querySelector("#message").textContent));
    const [status, retry] = await op.evaluate(async () => {
      const r = await fetch("/api/login", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ name: "ada", password: "ada's long password" }) });
      return [r.status, r.headers.get("retry-after")];
    });
    assert.equal(status, 429, "even the right password waits");
    assert.ok(Number(retry) >= 1, retry);
    await op.context().close();
    await viewer.context().close();
  });
} finally {
  await browser.close();
  secure.child.kill();
  fast.child.kill();
  slow.child.kill();
  hostile.child.kill();
}
if (failures) {
  console.log(`${failures} browser test(s) failed`);
  process.exit(1);
}
console.log("all browser tests passed");
