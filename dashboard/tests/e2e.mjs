// The dashboard in headless Chromium (Debian's, driven by playwright-core) against a real
// `phri server` and a simulated `phri bridge` started here. Screenshots of each view go to
// dashboard/test-artifacts/. Run: PHRI=../target/release/phri node tests/e2e.mjs
//
// With PHRI_BENCH_FILL_S=N it is the dashboard's benchmark instead (docs/benchmarks.md): it
// fills the live charts for N seconds, then measures the frame rate and the latency from the
// bridge's period to the page over 5 s, and checks only that the page keeps drawing.
import { spawn } from "node:child_process";
import { mkdirSync, mkdtempSync, writeFileSync } from "node:fs";
import { createServer } from "node:net";
import { tmpdir } from "node:os";
import { join, resolve } from "node:path";
import { chromium } from "playwright-core";

const PHRI = resolve(process.env.PHRI ?? "../target/debug/phri");
const TOKEN = "dashboard-e2e-token-0123456789";
const ART = resolve("test-artifacts");
mkdirSync(ART, { recursive: true });

const freePort = () =>
  new Promise((ok) => {
    const s = createServer();
    s.listen(0, "127.0.0.1", () => {
      const p = s.address().port;
      s.close(() => ok(p));
    });
  });

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function until(what, f, ms = 30000) {
  const end = Date.now() + ms;
  for (;;) {
    try {
      const v = await f();
      if (v) return v;
    } catch {
      // not yet: try again until the deadline
    }
    if (Date.now() > end) throw new Error(`timed out: ${what}`);
    await sleep(100);
  }
}

const BENCH_FILL_S = Number(process.env.PHRI_BENCH_FILL_S ?? 0);

let failures = 0;
const results = [];
// `when`: "test" (the default run), "bench" (PHRI_BENCH_FILL_S set) or "both".
async function step(name, f, when = "test") {
  if (when !== "both" && (when === "bench") !== BENCH_FILL_S > 0) return;
  try {
    await f();
    results.push(`ok   ${name}`);
  } catch (e) {
    failures++;
    results.push(`FAIL ${name}: ${e.message}`);
  }
}

const tmp = mkdtempSync(join(tmpdir(), "phri-dash-"));
const [http, zport] = [await freePort(), await freePort()];
const robot = `dash${process.pid}`;
writeFileSync(
  join(tmp, "server.toml"),
  `[http]\nlisten = "127.0.0.1:${http}"\nopen_reads_on_loopback = false\n[storage]\ndata_dir = "${tmp}/data"\n[zenoh]\nlisten = ["tcp/127.0.0.1:${zport}"]\n`,
);
writeFileSync(
  join(tmp, "bridge.toml"),
  `robot = "${robot}"\nbackend = "sim"\n[sim]\nfriction = 0.0\n[realtime]\npriority = 0\nlock_memory = false\n[zenoh]\nmode = "client"\nconnect = ["tcp/127.0.0.1:${zport}"]\nlisten = []\n`,
);
// A second robot on the same router, for the robot selector.
const other = `${robot}-b`;
mkdirSync(join(tmp, other));
writeFileSync(
  join(tmp, other, "bridge.toml"),
  `robot = "${other}"\nbackend = "sim"\n[sim]\nfriction = 0.0\n[realtime]\npriority = 0\nlock_memory = false\n[zenoh]\nconnect = ["tcp/127.0.0.1:${zport}"]\n`,
);
const env = { ...process.env, PHRI_TOKEN: TOKEN };
const procs = [
  spawn(PHRI, ["server", "--config", join(tmp, "server.toml")], {
    env,
    stdio: process.env.E2E_DEBUG ? "inherit" : "ignore",
  }),
  spawn(PHRI, ["bridge", "--config", join(tmp, "bridge.toml")], { stdio: "ignore", cwd: tmp }),
  spawn(PHRI, ["bridge", "--config", "bridge.toml"], { stdio: "ignore", cwd: join(tmp, other) }),
];
const base = `http://127.0.0.1:${http}`;
const rest = async (method, path, body) => {
  const r = await fetch(`${base}/api${path}`, {
    method,
    headers: { Authorization: `Bearer ${TOKEN}`, ...(body ? { "Content-Type": "application/json" } : {}) },
    body: body && JSON.stringify(body),
  });
  return r.json();
};

let browser;
try {
  const state = await until("the robot's state", async () => (await rest("GET", `/robots/${robot}`)).state);
  // A 3 s minimum-jerk move from where the simulated arm is.
  const [x0, y0, z0] = state.p;
  let csv = "t,x,y,z\n";
  for (let i = 0; i <= 3000; i++) {
    const s = i / 3000;
    const h = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5;
    csv += `${i / 1000},${x0},${y0 + 0.12 * h},${z0 - 0.05 * h}\n`;
  }

  browser = await chromium.launch({
    executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
    args: [
      "--headless",
      "--no-sandbox",
      "--disable-gpu",
      "--disable-quic",
      "--no-first-run",
      "--disable-background-networking",
      "--disable-component-update",
      "--disable-sync",
    ],
  });
  const page = await browser.newPage({ viewport: { width: 1400, height: 1300 }, acceptDownloads: true });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  // Every request the Content-Security-Policy refuses is a failure: the page must need nothing
  // it forbids.
  await page.addInitScript(() =>
    document.addEventListener("securitypolicyviolation", (e) =>
      (window.cspViolations = window.cspViolations ?? []).push(`${e.violatedDirective} ${e.blockedURI}`),
    ),
  );
  // Reads are closed on loopback here: every request, the stream and the downloads need the
  // token, which the page takes from the fragment (never sent to the server) and keeps for the
  // tab; what opens by URL carries a single-use ticket instead.
  const urls = [];
  page.on("request", (r) => urls.push(r.url()));
  page.on("websocket", (ws) => urls.push(ws.url()));
  await page.goto(`${base}/#token=${TOKEN}`);

  await step(
    "the Live view receives data and its values change",
    async () => {
      // Two robots: the first of the list is selected; the test drives `robot` first.
      await until("both robots listed", async () => (await page.locator("#robot option").count()) === 2);
      await page.selectOption("#robot", robot);
      await until("live", () =>
        page.evaluate((id) => window.phri.robot === id && window.phri.status === "live", robot),
      );
      const a = await page.evaluate(() => window.phri.latest.seq);
      await sleep(500);
      const b = await page.evaluate(() => window.phri.latest.seq);
      if (!(b > a)) throw new Error(`seq ${a} -> ${b}`);
      const k = await page.textContent('[data-readout="k"]');
      if (!k || k === "–") throw new Error(`readout ${k}`);
      await page.screenshot({ path: join(ART, "live.png") });
    },
    "both",
  );

  await step("an invalid upload shows the server's error", async () => {
    await page.click('[data-view="models"]');
    await page.setInputFiles("#upload", {
      name: "bad.csv",
      mimeType: "text/csv",
      buffer: Buffer.from("t,x,y,z\n0,0.5,0,0.4\n0.1,abc,0,0.4\n"),
    });
    await until("error", async () => (await page.textContent("#upload-msg")).includes("line 3"));
    await page.screenshot({ path: join(ART, "upload-error.png") });
  });

  await step("upload a demonstration and train a model", async () => {
    await page.setInputFiles("#upload", { name: "demo.csv", mimeType: "text/csv", buffer: Buffer.from(csv) });
    await until("stored", async () =>
      (await page.textContent("#upload-msg")).includes("stored demonstration"),
    );
    await page.click("[data-train]");
    await until("model row", async () => (await page.locator("#models tr").count()) > 1);
    await page.locator("#models button").first().click();
    await sleep(300);
    await page.screenshot({ path: join(ART, "models.png") });
  });

  await step("start a cycle, see it finish and the run appear", async () => {
    await page.click('[data-view="live"]');
    await until("model option", async () => (await page.locator("#model option").count()) > 0);
    await page.click("#start");
    await until("running", () => page.evaluate(() => window.phri.latest?.mode === "running"), 15000);
    await sleep(1000);
    await page.screenshot({ path: join(ART, "live-cycle.png") });
    await until("run stored", async () => (await rest("GET", "/runs")).length === 1, 60000);
    await page.click('[data-view="runs"]');
    await until("run row", async () => (await page.locator("#runs tr").count()) === 2);
    await page.click("[data-run]");
    await until("run plot", async () => (await page.locator("#run-plot canvas").count()) > 0);
    await page.screenshot({ path: join(ART, "runs.png") });
  });

  await step("the robot selector switches to the other robot and back", async () => {
    await until("both robots listed", async () => (await page.locator("#robot option").count()) === 2);
    await page.selectOption("#robot", other);
    // Its stream, not the first robot's: it has run no cycle, the first one has.
    await until("the other robot's stream", () =>
      page.evaluate((id) => window.phri.robot === id && window.phri.status === "live", other),
    );
    await until("the other robot's samples", () => page.evaluate(() => window.phri.latest?.cycle === 0));
    if (!urls.some((u) => u.includes(`/robots/${other}/stream?`)))
      throw new Error(`no stream of ${other} was opened`);
    await page.screenshot({ path: join(ART, "other-robot.png") });
    await page.selectOption("#robot", robot);
    await until("the first robot's samples again", () =>
      page.evaluate((id) => window.phri.robot === id && window.phri.latest?.cycle >= 1, robot),
    );
  });

  await step("the run's CSV downloads from the dashboard, through a ticket", async () => {
    const [download] = await Promise.all([
      page.waitForEvent("download", { timeout: 15000 }),
      page.click('#runs [data-file="csv"]'),
    ]);
    const path = await download.path();
    const { readFileSync } = await import("node:fs");
    const text = readFileSync(path, "utf8");
    const [header, ...rows] = text.trim().split("\n");
    if (!header.startsWith("seq,mode,t,")) throw new Error(`header ${header.slice(0, 60)}`);
    const runs = await rest("GET", "/runs");
    if (rows.length !== runs[0].samples)
      throw new Error(`${rows.length} rows, the run has ${runs[0].samples} samples`);
    if (download.suggestedFilename() !== `run-${runs[0].id}.csv`)
      throw new Error(download.suggestedFilename());
  });

  await step("apply a gain change; a bad value is shown next to its field", async () => {
    await page.click('[data-view="gains"]');
    await until(
      "gains form",
      async () => (await page.locator('input[name="stiffness.k_max"]').count()) === 1,
    );
    await page.fill('input[name="stiffness.k_max"]', "-3");
    await page.click("#apply");
    await until("field error", async () =>
      (await page.textContent('[data-error="stiffness.k_max"]')).includes("k_max"),
    );
    await page.fill('input[name="stiffness.k_max"]', "1500");
    await page.click("#apply");
    await until(
      "applied",
      async () => (await rest("GET", `/robots/${robot}/gains`)).stiffness.k_max === 1500,
    );
    await page.screenshot({ path: join(ART, "gains.png") });
  });

  await step("a drag in the sim applies a force and k drops", async () => {
    await page.click('[data-view="live"]');
    await until("idle", () => page.evaluate(() => window.phri.latest?.mode === "idle"), 30000);
    await page.click("#start");
    await until("running", () => page.evaluate(() => window.phri.latest?.mode === "running"), 15000);
    await sleep(800);
    const before = await page.evaluate(() => window.phri.latest.k);
    // Grab the end-effector in the top view and pull it 4 cm sideways (in x).
    await page.locator("#path").scrollIntoViewIfNeeded();
    const box = await page.locator("#path").boundingBox();
    const [sx, sy] = await page.evaluate(() => window.phri.screen(0));
    const size = await page.evaluate(() => [
      document.getElementById("path").width,
      document.getElementById("path").height,
    ]);
    const cx = box.x + (sx * box.width) / size[0];
    const cy = box.y + (sy * box.height) / size[1];
    await page.mouse.move(cx, cy);
    await page.mouse.down();
    let minK = before;
    for (let i = 0; i < 12; i++) {
      await page.mouse.move(cx + 60, cy, { steps: 2 });
      await sleep(100);
      minK = Math.min(minK, await page.evaluate(() => window.phri.latest.k));
    }
    await page.screenshot({ path: join(ART, "drag.png") });
    await page.mouse.up();
    if (!(minK < 0.8 * before)) throw new Error(`k ${before} -> min ${minK}`);
  });

  await step(
    `frame rate and latency with 7 signals x ${BENCH_FILL_S} s at 100 Hz in the charts`,
    async () => {
      await page.click('[data-view="live"]');
      await sleep(BENCH_FILL_S * 1000); // fill the window (30 s by default: 31 s fills it)
      const [f0, t0] = await page.evaluate(() => [window.phri.frames(), performance.now()]);
      await sleep(5000);
      const [f1, t1] = await page.evaluate(() => [window.phri.frames(), performance.now()]);
      const fps = ((f1 - f0) * 1000) / (t1 - t0);
      const lat = await page.evaluate(() => window.phri.drawLatency.slice(-2000).sort((a, b) => a - b));
      const q = (p) => lat[Math.floor(p * (lat.length - 1))];
      console.log(
        `fps ${fps.toFixed(1)}; bridge period to page: p50 ${q(0.5).toFixed(1)} ms, p95 ${q(0.95).toFixed(1)} ms (${lat.length} samples)`,
      );
      // A figure, not a threshold: only that the page kept drawing and receiving.
      if (!(f1 > f0) || lat.length === 0)
        throw new Error(`frames ${f0} -> ${f1}, ${lat.length} latency samples`);
    },
    "bench",
  );

  await step(
    "no script error on the page, nothing the CSP refused, no token in a URL",
    async () => {
      if (errors.length) throw new Error(errors.join("; "));
      const csp = await page.evaluate(() => window.cspViolations ?? []);
      if (csp.length) throw new Error(`CSP refused: ${csp.join("; ")}`);
      const leaked = urls.filter((u) => u.includes(TOKEN));
      if (leaked.length) throw new Error(`the token in ${leaked.length} URLs: ${leaked[0]}`);
      if (!urls.some((u) => u.includes("/stream?") && u.includes("ticket=")))
        throw new Error("the stream was opened without a ticket");
    },
    "both",
  );
} catch (e) {
  failures++;
  results.push(`FAIL setup: ${e.message}`);
} finally {
  await browser?.close();
  for (const p of procs) p.kill("SIGTERM");
}
console.log(results.join("\n"));
console.log(
  `dashboard ${BENCH_FILL_S > 0 ? "bench" : "e2e"}: ${results.length - failures} passed, ${failures} failed`,
);
process.exit(failures ? 1 : 0);
