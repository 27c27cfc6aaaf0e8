// The dashboard in headless Chromium (Debian's, driven by playwright-core) against a real
// `phri server` and a simulated `phri bridge` started here. Screenshots of each view go to
// dashboard/test-artifacts/. Run: PHRI=../target/release/phri node tests/e2e.mjs
//
// With PHRI_BENCH_FILL_S=N it is the dashboard's benchmark instead (docs/benchmarks.md): it
// fills the live charts for N seconds, then measures the frame rate and the latency from the
// bridge's period to the page over 5 s, and checks only that the page keeps drawing.
import { spawn } from "node:child_process";
import { mkdirSync, mkdtempSync, readFileSync, writeFileSync } from "node:fs";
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

/** Waits until the robot the page shows is in `mode`; a timeout says what the page had. */
async function untilMode(page, mode, ms) {
  try {
    await until(mode, () => page.evaluate((m) => window.phri.latest?.mode === m, mode), ms);
  } catch (e) {
    const had = await page.evaluate(() => {
      const s = window.phri.latest;
      const fault = window.phri.fault;
      return { status: window.phri.status, mode: s?.mode, cycle: s?.cycle, t: s?.t, x: s?.x, fault };
    });
    throw new Error(`${e.message}: the page had ${JSON.stringify(had)}`);
  }
}

/** The cycle ended before the interaction reached the arm: a loaded host (a page that takes
 * seconds to answer) spent the cycle before the drag began. No verdict on the robot. */
class CycleOver extends Error {}

/** Runs `attempt` (one cycle and its drag) until it gives a verdict: a CycleOver is not one, and
 * the attempt is made again on a new cycle, at most three times. */
async function onACycle(attempt) {
  for (let i = 1; ; i++) {
    try {
      return await attempt();
    } catch (e) {
      if (!(e instanceof CycleOver) || i === 3) throw e;
      console.log(`attempt ${i}: ${e.message}; once more on a new cycle`);
    }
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
  spawn(PHRI, ["bridge", "--config", join(tmp, "bridge.toml")], {
    stdio: process.env.E2E_DEBUG ? "inherit" : "ignore",
    cwd: tmp,
  }),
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

// The URDF's joints (origin and axis), parsed here from the file the page bundles: the oracle
// for the 3-D scene's link transforms.
const URDF_TEXT = readFileSync(resolve("../sim/urdf/lwr4plus.urdf"), "utf8");
const URDF_JOINTS = [...URDF_TEXT.matchAll(/<joint name="([^"]+)" type="revolute">([\s\S]*?)<\/joint>/g)].map(
  ([, name, body]) => ({
    name,
    parent: body.match(/<parent link="([^"]+)"/)[1],
    child: body.match(/<child link="([^"]+)"/)[1],
    xyz: body
      .match(/<origin xyz="([^"]+)" rpy="0 0 0"/)[1]
      .split(" ")
      .map(Number),
    axis: body
      .match(/<axis xyz="([^"]+)"/)[1]
      .split(" ")
      .map(Number),
  }),
);
// Column-major 4x4 (three.js's Matrix4.toArray): element (row r, column c) is m[4c + r].
const at = (m, r, c) => m[4 * c + r];
function relative(parent, child) {
  // parent^-1 child for rigid transforms: R = Rp^T Rc, t = Rp^T (tc - tp).
  const R = [0, 1, 2].map((r) =>
    [0, 1, 2].map((c) => [0, 1, 2].reduce((s, k) => s + at(parent, k, r) * at(child, k, c), 0)),
  );
  const d = [0, 1, 2].map((k) => at(child, k, 3) - at(parent, k, 3));
  const t = [0, 1, 2].map((r) => [0, 1, 2].reduce((s, k) => s + at(parent, k, r) * d[k], 0));
  return { R, t };
}
/** Each joint's angle in the scene: the rotation about its axis from the parent link's frame
 * (moved by the joint's origin) to the child's; and the largest misplacement of a child frame. */
function sceneAngles(links) {
  let offset = 0;
  const angles = URDF_JOINTS.map((j) => {
    const { R, t } = relative(links[j.parent], links[j.child]);
    offset = Math.max(offset, Math.hypot(t[0] - j.xyz[0], t[1] - j.xyz[1], t[2] - j.xyz[2]));
    const a = j.axis;
    const sin = (a[0] * (R[2][1] - R[1][2]) + a[1] * (R[0][2] - R[2][0]) + a[2] * (R[1][0] - R[0][1])) / 2;
    const cos = (R[0][0] + R[1][1] + R[2][2] - 1) / 2;
    return Math.atan2(sin, cos);
  });
  return { angles, offset };
}
const norm3 = (v) => Math.hypot(v[0], v[1], v[2]);
// The demonstrated movement, m: a straight line, so its direction is known before any state.
const MOVE = [0, 0.12, -0.05];

let browser;
try {
  const state = await until("the robot's state", async () => (await rest("GET", `/robots/${robot}`)).state);
  // A 5 s minimum-jerk move from where the simulated arm is (long enough for the 3-D drag and
  // what follows its release to happen while the cycle runs).
  const [x0, y0, z0] = state.p;
  let csv = "t,x,y,z\n";
  for (let i = 0; i <= 5000; i++) {
    const s = i / 5000;
    const h = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5;
    csv += `${i / 1000},${x0},${y0 + MOVE[1] * h},${z0 + MOVE[2] * h}\n`;
  }

  browser = await chromium.launch({
    executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
    args: [
      "--headless",
      "--no-sandbox",
      "--disable-gpu",
      // WebGL in software (SwiftShader) for the 3-D view, as a machine without a GPU has it.
      "--use-angle=swiftshader",
      "--enable-unsafe-swiftshader",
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
  // The console's errors too (a missing file such as a favicon is one on every load).
  // The two expected: the browser reports the server's 422 to the bad upload and to the gains
  // step's refused value.
  page.on("console", (m) => {
    if (m.type() !== "error") return;
    const refused =
      m.text().includes("status of 422") &&
      [`/robots/${robot}/gains`, "/demonstrations?name=bad.csv"].some((u) => m.location().url.endsWith(u));
    if (!refused) errors.push(`console: ${m.text()} (${m.location().url})`);
  });
  // The bodies of the operator forces the page sends (`teleop`, through the server).
  const pushes = [];
  page.on("request", (r) => r.url().endsWith("/teleop") && pushes.push(JSON.parse(r.postData()).force));
  // Every request the Content-Security-Policy refuses is a failure: the page must need nothing
  // it forbids.
  await page.addInitScript(() =>
    document.addEventListener("securitypolicyviolation", (e) =>
      (window.cspViolations = window.cspViolations ?? []).push(`${e.violatedDirective} ${e.blockedURI}`),
    ),
  );
  // A gamepad the test moves by hand (window.e2ePad): the Gamepad API's getGamepads() reads
  // it, as it would a pad on USB. Unplugged until the gamepad step plugs it in.
  await page.addInitScript(() => {
    const buttons = Array.from({ length: 17 }, () => ({ pressed: false, touched: false, value: 0 }));
    const pad = { id: "e2e pad (STANDARD GAMEPAD)", index: 0, connected: false, mapping: "standard" };
    Object.assign(pad, { timestamp: 0, axes: [0, 0, 0, 0], buttons, vibrationActuator: null });
    window.e2ePad = pad;
    Object.defineProperty(Navigator.prototype, "getGamepads", {
      configurable: true,
      value: () => [pad.connected ? pad : null, null, null, null],
    });
  });
  // Reads are closed on loopback here: every request, the stream and the downloads need the
  // token, which the page takes from the fragment (never sent to the server) to sign in once:
  // a session cookie stands for it from then on, and the page keeps no token.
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
        page.evaluate(
          (id) => window.phri.robot === id && window.phri.status === "live" && window.phri.latest != null,
          robot,
        ),
      );
      const a = await page.evaluate(() => window.phri.latest.seq);
      await until(`a state newer than ${a}`, () => page.evaluate((seq) => window.phri.latest.seq > seq, a));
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
    await untilMode(page, "running", 60000);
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

  await step("the run's CSV downloads from the dashboard, on the session's cookie", async () => {
    const [download] = await Promise.all([
      page.waitForEvent("download", { timeout: 15000 }),
      page.click('#runs [data-file="csv"]'),
    ]);
    const path = await download.path();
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
    // Out of its own range: the page says so next to the field and sends nothing.
    const puts = urls.length;
    await page.fill('input[name="stiffness.k_max"]', "-3");
    await page.click("#apply");
    await until("field error", async () =>
      (await page.textContent('[data-error="stiffness.k_max"]')).includes("below 0"),
    );
    if (urls.slice(puts).some((u) => u.endsWith(`/robots/${robot}/gains`)))
      throw new Error("a gains request was sent for an invalid field");
    // Within its own range but not with k_c (k_c + k_max at most 5000): the server's refusal.
    await page.fill('input[name="stiffness.k_max"]', "4995");
    await page.click("#apply");
    await until("the server's refusal", () =>
      page.evaluate(() =>
        [document.getElementById("gains-status"), ...document.querySelectorAll("#gains [data-error]")].some(
          (e) => e.textContent.includes("5000"),
        ),
      ),
    );
    // The law is a choice, a flag a checkbox.
    if ((await page.locator('select[name="timing.law"] option').count()) !== 4)
      throw new Error("timing.law is no choice");
    if ((await page.getAttribute('input[name="impedance.feedforward"]', "type")) !== "checkbox")
      throw new Error("feedforward is no checkbox");
    await page.fill('input[name="stiffness.k_max"]', "1500");
    await page.click("#apply");
    await until(
      "applied",
      async () => (await rest("GET", `/robots/${robot}/gains`)).stiffness.k_max === 1500,
    );
    await page.screenshot({ path: join(ART, "gains.png") });
  });

  await step("a drag in the sim applies a force and k drops", () =>
    onACycle(async () => {
      await page.click('[data-view="live"]');
      await untilMode(page, "idle", 30000);
      await page.click("#start");
      await untilMode(page, "running", 60000);
      const before = await page.evaluate(() => window.phri.latest.k);
      // Grab the end-effector in the top view and pull it 3 cm sideways (in x, across the path:
      // 12 N from the drag's spring, under its 20 N cap).
      await page.locator("#path").scrollIntoViewIfNeeded();
      const box = await page.locator("#path").boundingBox();
      const [[sx, sy], [tx, ty]] = await page.evaluate(() => {
        const p = window.phri.latest.p;
        return [window.phri.screen(0), window.phri.screen(0, [p[0] + 0.03, p[1], p[2]])];
      });
      const size = await page.evaluate(() => [
        document.getElementById("path").width,
        document.getElementById("path").height,
      ]);
      const client = (x, y) => [box.x + (x * box.width) / size[0], box.y + (y * box.height) / size[1]];
      const [cx, cy] = client(sx, sy);
      const [gx, gy] = client(tx, ty);
      await page.mouse.move(cx, cy);
      await page.mouse.down();
      // Held until the robot yields (k below 80 % of where it was), however long this host
      // takes: the verdict is the robot's reaction, not what a fixed window caught of it.
      // Only the cycle's states count: an idle state reports no stiffness (k 0) and would pass
      // for a yield.
      let minK = before;
      let vmax = 0;
      let felt = false;
      const end = Date.now() + 20000;
      for (;;) {
        await page.mouse.move(gx, gy, { steps: 2 });
        await sleep(100);
        const s = await page.evaluate(() => window.phri.latest);
        if (s.mode !== "running") {
          await page.mouse.up();
          const had = `k ${before} -> min ${minK} while the drag was held (mode ${s.mode})`;
          throw felt
            ? new Error(had)
            : new CycleOver(`the cycle ended before the drag reached the arm: ${had}`);
        }
        felt ||= norm3(s.f) > 0;
        minK = Math.min(minK, s.k);
        vmax = Math.max(vmax, norm3(s.v));
        if (minK < 0.8 * before) break;
        if (Date.now() > end) {
          await page.mouse.up();
          throw new Error(`k ${before} -> min ${minK} while the drag was held 20 s`);
        }
      }
      console.log(
        `2-D drag: k ${before.toFixed(0)} -> ${minK.toFixed(0)} N/m, at most ${vmax.toFixed(2)} m/s`,
      );
      await page.screenshot({ path: join(ART, "drag.png") });
      await page.mouse.up();
      if (!(minK < 0.8 * before)) throw new Error(`k ${before} -> min ${minK}`);
    }),
  );

  await step("the 3-D view draws the arm at the state's joint angles", async () => {
    await page.click('[data-view="live"]');
    await until("the 3-D scene posed", () => page.evaluate(() => window.phri.arm3d?.()?.q != null));
    await page.locator("#arm3d").scrollIntoViewIfNeeded();
    await page.locator("#arm3d").screenshot({ path: join(ART, "arm3d.png") });
    // One frame's scene and the state it was drawn from, read together.
    const { q, links, p } = await page.evaluate(() => {
      const scene = window.phri.arm3d();
      return { q: scene.q, links: scene.linkMatrices(), p: scene.drawnAt };
    });
    if (URDF_JOINTS.length !== 7) throw new Error(`${URDF_JOINTS.length} joints in the URDF`);
    const { angles, offset } = sceneAngles(links);
    const worst = Math.max(
      ...angles.map((a, i) => Math.abs(Math.atan2(Math.sin(a - q[i]), Math.cos(a - q[i])))),
    );
    if (!(worst < 1e-6)) throw new Error(`joint angles off by ${worst} rad: scene ${angles}, state ${q}`);
    if (!(offset < 1e-9)) throw new Error(`a link frame is ${offset} m from its joint's origin`);
    // The flange (link 7's origin) in the scene is where the bridge's kinematics put the arm.
    const f = links.lwr_link_7;
    const miss = Math.hypot(f[12] - p[0], f[13] - p[1], f[14] - p[2]);
    if (!(miss < 1e-6)) throw new Error(`flange ${f.slice(12, 15)} vs the state's p ${p}: ${miss} m`);
    // And it is drawn: the arm's orange (the URDF's rgba 0.85 0.55 0.15: hue 34 degrees, which
    // light and shade leave alone) covers part of the canvas. The grab handle is redder (hue 14).
    const orange = await page.evaluate(() => {
      const c = document.getElementById("arm3d");
      const g = Object.assign(document.createElement("canvas"), {
        width: c.width,
        height: c.height,
      }).getContext("2d");
      // Drawn and read in one task: the view keeps no drawing buffer between frames.
      window.phri.arm3d().render();
      g.drawImage(c, 0, 0);
      const d = g.getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) {
        const [r, gr, b] = [d[i], d[i + 1], d[i + 2]];
        if (!(r > gr && gr > b) || r < 100 || (r - b) / r < 0.35) continue;
        const hue = (60 * (gr - b)) / (r - b);
        if (hue > 26 && hue < 42) n++;
      }
      return n;
    });
    if (!(orange > 2000)) throw new Error(`${orange} orange pixels in the 3-D view`);
  });

  await step(
    "a 3-D drag moves the arm in the drag's direction, lowers k, and its release ends the force",
    () =>
      onACycle(async () => {
        await untilMode(page, "idle", 60000);
        // The force estimate's bias (the simulator's, and its noise) before anybody pushes, read
        // at rest before the cycle, so that the cycle's time goes to the drag.
        const rest = [];
        for (let i = 0; i < 20; i++) {
          rest.push(await page.evaluate(() => window.phri.latest.f_ext));
          await sleep(30);
        }
        const bias = [0, 1, 2].map((k) => rest.reduce((s, f) => s + f[k], 0) / rest.length);
        const applied = (f) => norm3([0, 1, 2].map((k) => f[k] - bias[k]));
        await page.click("#start");
        // After the click, which scrolls the button into view.
        await page.locator("#arm3d").scrollIntoViewIfNeeded();
        await untilMode(page, "running", 60000);
        const before = await page.evaluate(() => window.phri.latest.k);
        // Drag against the movement, on the screen: the person is slower than the robot, tau
        // grows, and the cycle is still running when the drag ends and after it. Its direction
        // is the demonstration's (a straight line), known without waiting for the reference to
        // move. Aimed at the handle where the scene last drew it, and only once the pointer
        // there hits it: a press beside it would orbit the camera instead (a loaded host draws
        // the arm less often than states arrive).
        const aim = () =>
          page.evaluate((move) => {
            const s = window.phri.arm3d();
            const p = s.drawnAt ?? window.phri.latest.p;
            const n = Math.hypot(...move);
            const c = s.toClient(p);
            const ahead = s.toClient(p.map((x, k) => x - (0.05 * move[k]) / n));
            const d = [ahead[0] - c[0], ahead[1] - c[1]];
            const u = d.map((x) => x / Math.hypot(...d));
            // Where the pointer's moves land in the view plane: the drag's direction in the world.
            const a = s.onViewPlane(c[0], c[1], p);
            const b = s.onViewPlane(c[0] + 40 * u[0], c[1] + 40 * u[1], p);
            const w = [0, 1, 2].map((k) => b[k] - a[k]);
            return { c, u, dir: w.map((x) => x / Math.hypot(...w)), hit: s.hits("handle", c[0], c[1]) };
          }, MOVE);
        const { c, u, dir } = await until("the handle under the pointer", async () => {
          const a = await aim();
          return a.hit && a;
        });
        const [cx, cy] = c;
        const at = (px) => [cx + px * u[0], cy + px * u[1]];
        const pushesBefore = pushes.length;
        await page.mouse.move(cx, cy);
        await page.mouse.down();
        let minK = before;
        let moved = -Infinity;
        let arrow = false;
        let vmax = 0;
        let felt = false;
        const look = async () => {
          const s = await page.evaluate(() => ({
            ...window.phri.latest,
            arrow: window.phri.arm3d().forceShown(),
          }));
          // Only the cycle's states count (an idle one reports k 0). A cycle over before the
          // drag was felt is no verdict: the host was too slow to begin it in time.
          if (s.mode !== "running") {
            if (felt) return s;
            await page.mouse.up();
            throw new CycleOver(`the cycle ended before the drag reached the arm (mode ${s.mode})`);
          }
          felt ||= norm3(s.f) > 0;
          minK = Math.min(minK, s.k);
          vmax = Math.max(vmax, norm3(s.v));
          moved = Math.max(
            moved,
            [0, 1, 2].reduce((a, k) => a + (s.p[k] - s.p_d[k]) * dir[k], 0),
          );
          arrow ||= s.arrow;
          return s;
        };
        for (let i = 1; i <= 10; i++) {
          await page.mouse.move(...at(5 * i), { steps: 2 });
          await sleep(100);
          await look();
        }
        // Held where the steps left it until the robot has yielded and moved, however long this
        // host takes (the verdict is the robot's reaction, not what a fixed window caught).
        for (
          const end = Date.now() + 20000;
          !(minK < 0.8 * before && moved > 0.005 && arrow) && Date.now() < end;
        ) {
          await page.mouse.move(...at(50), { steps: 1 });
          await sleep(100);
          if ((await look()).mode !== "running") break;
        }
        await page.screenshot({ path: join(ART, "drag3d.png") });
        // A last pull, well ahead of the arm, so that the drag's whole force (its 20 N cap) is
        // released.
        await page.mouse.move(...at(110), { steps: 2 });
        await sleep(300);
        // What the controller takes in: the force conditioned for eq. (14) (a 5 Hz low-pass and a
        // 5 N dead band, docs/control.md), exactly zero without a push; and the raw estimate.
        // Released while that force is held: it is read until it passes 1 N, for up to 5 s. It
        // runs near the dead band, so the speed fade, the operator tank, or a stall of the
        // browser, the server or the bridge longer than the 150 ms deadman can take it under
        // for a moment (ci52 read 0 N once).
        let last = await page.evaluate(() => window.phri.latest);
        for (const end = Date.now() + 5000; !(norm3(last.f) > 1) && Date.now() < end;) {
          await sleep(20);
          last = await page.evaluate(() => window.phri.latest);
        }
        const held = norm3(last.f);
        const heldRaw = applied(last.f_ext);
        await page.mouse.up();
        // The states from the release on, in the bridge's time, as the page receives them.
        const after = await page.evaluate(
          () =>
            new Promise((done) => {
              const t0 = window.phri.releasedAt;
              const seen = [];
              const tick = () => {
                const s = window.phri.latest;
                if (s.t > t0 && (!seen.length || s.t > seen[seen.length - 1][0]))
                  seen.push([s.t, Math.hypot(...s.f)]);
                if (s.t > t0 + 1.5) done({ t0, seen });
                else requestAnimationFrame(tick);
              };
              tick();
            }),
        );
        if (pushes.length <= pushesBefore) throw new Error("the drag sent no force");
        if (!(minK < 0.8 * before)) throw new Error(`k ${before} -> min ${minK}`);
        if (!(moved > 0.005))
          throw new Error(`the arm moved ${moved} m off its reference in the drag's direction`);
        if (!arrow) throw new Error("no force arrow while dragging");
        if (!(held > 1))
          throw new Error(
            `only ${held} N (${heldRaw} N raw) held at the release, in mode ${last.mode} at t ${last.t} (operator's force ${last.f_op}, its tank ${last.op_tank} J, its delay ${last.op_delay_ms} ms, speed ${norm3(last.v)} m/s): nothing to end`,
          );
        const zero = pushes[pushes.length - 1];
        if (zero.some((c) => c !== 0)) throw new Error(`the last force sent is ${zero}, not zero`);
        // Ended: a state whose conditioned force is back inside the dead band (zero) within the
        // 1.5 s watched, and it stays ended. How soon is reported, not asserted: it runs through
        // the browser, the server and Zenoh (usually 0.1-0.2 s; ci36 once saw 0.33 s under load).
        const gone = after.seen.find(([, f]) => f === 0);
        if (!gone)
          throw new Error(`the force did not end within 1.5 s: ${after.seen.map(([, f]) => f.toFixed(1))}`);
        const late = after.seen.filter(([t]) => t > gone[0]);
        if (late.some(([, f]) => f !== 0))
          throw new Error(`a force came back after it ended: ${late.map(([, f]) => f.toFixed(1))}`);
        console.log(
          `3-D drag: k ${before.toFixed(0)} -> ${minK.toFixed(0)} N/m, ${(moved * 1000).toFixed(1)} mm off the reference in the drag's direction, ${held.toFixed(1)} N conditioned (${heldRaw.toFixed(1)} N raw) held, ended ${((gone[0] - after.t0) * 1000).toFixed(0)} ms after the release, at most ${vmax.toFixed(2)} m/s`,
        );
      }),
  );

  await step("a gamepad jogs the idle arm while its deadman is held, and only then", async () => {
    await untilMode(page, "idle", 60000);
    const latest = () => page.evaluate(() => window.phri.latest);
    const gap = (a, b) => norm3([0, 1, 2].map((k) => a[k] - b[k]));
    await page.evaluate(() => (window.e2ePad.connected = true));
    await until("the pad shown", async () => (await page.textContent("#gamepad")).includes("e2e pad"));
    // The left stick up, full deflection (+x), without the deadman: nothing is sent.
    const p0 = (await latest()).p;
    const n0 = pushes.length;
    await page.evaluate(() => (window.e2ePad.axes[1] = -1));
    await sleep(500);
    if (pushes.length !== n0) throw new Error(`${pushes.length - n0} forces sent without the deadman`);
    const p1 = (await latest()).p;
    if (!(gap(p0, p1) < 0.002)) throw new Error(`the arm moved ${gap(p0, p1)} m without the deadman`);
    // The deadman held (L1): the pad's 20 N along +x, and the idle arm jogs along +x.
    await page.evaluate(() => (window.e2ePad.buttons[4].pressed = true));
    await until("the jog", async () => (await latest()).p[0] - p1[0] > 0.02);
    const p2 = (await latest()).p;
    const text = await page.textContent("#gamepad");
    if (!text.includes("pushing 20 N")) throw new Error(`the pad's line says: ${text}`);
    const sent = pushes.slice(n0);
    if (!sent.length || sent.some((f) => f[0] !== 20 || f[1] !== 0 || f[2] !== 0))
      throw new Error(`the pad sent ${JSON.stringify(sent.slice(0, 3))}...`);
    if (!(Math.hypot(p2[1] - p1[1], p2[2] - p1[2]) < 0.005))
      throw new Error(`the jog went across: ${p1} -> ${p2}`);
    // The deadman let go, the stick still up: one zero force, then nothing; the arm stops.
    await page.evaluate(() => (window.e2ePad.buttons[4].pressed = false));
    await until("a zero force sent", () => pushes[pushes.length - 1].every((c) => c === 0));
    // At rest: no operator force and under 5 mm/s in three polls in a row that span at least
    // 0.3 s of the bridge's time. One slow sample in the hold's settling is not rest (a run saw
    // the arm drift 3.7 mm after such a sample), and the span is the bridge's, not the wall's: a
    // loaded host answers the page's polls seconds apart, or many within one state.
    let still = [];
    let last;
    try {
      await until("the arm at rest, no operator force", async () => {
        const s = (last = await latest());
        const rest = (s.f_op ?? [0, 0, 0]).every((c) => c === 0) && norm3(s.v) < 0.005;
        still = rest ? [...still, s.t] : [];
        return still.length >= 3 && still[still.length - 1] - still[0] >= 0.3;
      });
    } catch (e) {
      const had = last && { mode: last.mode, t: last.t, v: norm3(last.v), f_op: last.f_op };
      throw new Error(`${e.message}: the last state ${JSON.stringify(had)}, ${pushes.length} forces sent`);
    }
    const n1 = pushes.length;
    const p3 = (await latest()).p;
    await sleep(500);
    const p4 = (await latest()).p;
    if (pushes.length !== n1)
      throw new Error(`${pushes.length - n1} forces sent after the deadman was let go`);
    if (!(gap(p3, p4) < 0.002))
      throw new Error(`the arm moved ${gap(p3, p4)} m after the deadman was let go`);
    await page.evaluate(() => {
      window.e2ePad.axes[1] = 0;
      window.e2ePad.connected = false;
    });
    console.log(
      `gamepad: ${((p4[0] - p1[0]) * 1000).toFixed(0)} mm along +x with the deadman held, 0 forces sent without it`,
    );
  });

  await step("two runs overlay, with the lineage, and one click retrains from a run", async () => {
    await untilMode(page, "idle", 60000);
    await until(
      "three runs stored",
      async () => (await rest("GET", "/runs")).filter((r) => r.robot === robot).length >= 3,
      60000,
    );
    const runs = (await rest("GET", "/runs")).filter((r) => r.robot === robot);
    const [a, b] = runs.slice(-2);
    await page.click('[data-view="runs"]');
    await until("run rows", async () => (await page.locator("[data-pick]").count()) >= 3);
    await page.check(`[data-pick="${a.id}"]`);
    await page.check(`[data-pick="${b.id}"]`);
    await page.click("#compare");
    await until("compared", () => page.evaluate(() => window.phri.compare?.().runs.length === 2));
    const c = await page.evaluate(() => window.phri.compare());
    if (`${c.runs}` !== `${a.id},${b.id}`) throw new Error(`compared ${c.runs}`);
    for (const id of [a.id, b.id])
      if (!(c.paths3d[`run ${id}`] > 50))
        throw new Error(`run ${id}'s 3-D path: ${JSON.stringify(c.paths3d)}`);
    if (`${c.series}` !== "2,2,2,2") throw new Error(`series per chart: ${c.series}`);
    await page.locator("#comparison").screenshot({ path: join(ART, "compare.png") });
    // The lineage lists each run under the model it ran.
    for (const r of [a, b])
      if (
        (await page.locator(`#lineage [data-model="${r.model_id}"] [data-lineage-run="${r.id}"]`).count()) !==
        1
      )
        throw new Error(`run ${r.id} is not under model ${r.model_id} in the lineage`);
    const models = (await rest("GET", "/models")).length;
    await page.click(`[data-retrain="${b.id}"]`);
    await until("retrained", async () => (await rest("GET", "/models")).length === models + 1, 30000);
    const m = (await rest("GET", "/models")).pop();
    if (m.run_id !== b.id) throw new Error(`the new model came from run ${m.run_id}`);
    await until(
      "the new model in the lineage",
      async () =>
        (await page.locator(`#lineage [data-lineage-run="${b.id}"] [data-model="${m.id}"]`).count()) === 1,
    );
    await page.screenshot({ path: join(ART, "lineage.png"), fullPage: true });
  });

  await step("the timing signals are charted and the law in force is explained", async () => {
    await page.click('[data-view="live"]');
    for (const key of ["xi", "path_error", "tau", "k_r", "err_r"])
      if ((await page.locator(`[data-signal="${key}"] canvas`).count()) === 0)
        throw new Error(`no ${key} chart`);
    // The simulated arm reports its orientation, which the state carries to the page.
    const q = await page.evaluate(() => window.phri.latest?.orientation);
    if (!(Array.isArray(q) && q.length === 4 && Math.abs(Math.hypot(...q) - 1) < 1e-6))
      throw new Error(`the state's orientation: ${JSON.stringify(q)}`);
    const gains = await rest("GET", `/robots/${robot}/gains`);
    await until("the explanation", async () =>
      ((await page.getAttribute('[data-signal="xi"]', "title")) ?? "").includes(`"${gains.timing.law}"`),
    );
    const why = await page.textContent("#timing-why");
    if (!why.includes(`±${gains.timing.lag_band * 1000} mm`)) throw new Error(why);
    const options = await page.locator("#robot option").allTextContents();
    if (!options.every((o) => /\((idle|running|moving_to_start|teach|fault|no state yet)\)$/.test(o)))
      throw new Error(`robot options without their mode: ${options}`);
  });

  await step(
    `frame rate and latency with the 3-D view and 11 charts x ${BENCH_FILL_S} s at 100 Hz`,
    async () => {
      await page.click('[data-view="live"]');
      await sleep(BENCH_FILL_S * 1000); // fill the window (30 s by default: 31 s fills it)
      const probe = () =>
        page.evaluate(() => [window.phri.frames(), performance.now(), window.phri.frameCost()]);
      const [f0, t0, c0] = await probe();
      await sleep(5000);
      const [f1, t1, c1] = await probe();
      const fps = ((f1 - f0) * 1000) / (t1 - t0);
      const per = (k) => ((c1[k] - c0[k]) / (f1 - f0)).toFixed(1);
      const lat = await page.evaluate(() => window.phri.drawLatency.slice(-2000).sort((a, b) => a - b));
      const q = (p) => lat[Math.floor(p * (lat.length - 1))];
      console.log(
        `fps ${fps.toFixed(1)}; bridge period to page: p50 ${q(0.5).toFixed(1)} ms, p95 ${q(0.95).toFixed(1)} ms (${lat.length} samples); per frame: charts ${per("charts")} ms, 3-D ${per("arm3d")} ms, paths ${per("paths")} ms`,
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
      // The page keeps no token: the session's cookie, which its scripts cannot read, stands
      // for it; it is HttpOnly and SameSite=Strict, and expires.
      const kept = await page.evaluate((t) => {
        const all = [...Object.values(sessionStorage), ...Object.values(localStorage), document.cookie];
        return (
          all.filter((v) => String(v).includes(t)).length + (document.cookie.includes("phri_session") ? 1 : 0)
        );
      }, TOKEN);
      if (kept) throw new Error("the token or the session is readable by the page");
      const session = (await page.context().cookies()).find((c) => c.name === "phri_session");
      if (!session || !session.httpOnly || session.sameSite !== "Strict" || !(session.expires > 0))
        throw new Error(`the session cookie: ${JSON.stringify(session)}`);
      if (!urls.some((u) => u.includes("/stream?")) || urls.some((u) => u.includes("ticket=")))
        throw new Error("the stream was not opened on its cookie alone");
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
