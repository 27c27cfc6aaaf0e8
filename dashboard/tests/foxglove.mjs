// The live Foxglove server (issue 15) against a real Foxglove client: the npm package
// @foxglove/ws-protocol (`FoxgloveClient`, over `ws`), as the Foxglove app speaks it.
//
// A real server (its Foxglove server on a free port) and a simulated bridge `lwr`. The client
// subscribes to the robot's topics and checks:
// - `state` decodes (the contract's JSON), each message a newer state than the one before,
//   200 of them within 30 s; the rate, in the bridge's own time, is printed, not
//   asserted (ci40 saw 87 Hz of the 100 configured with the host stalling the server);
// - every `tf` message chains from the base `lwr/lwr_link_0` to `lwr/flange`, and the chain,
//   composed here, puts the flange at the `p` of the state logged at the same time (the
//   bridge's simulator computes `p` by its own forward kinematics);
// - `scene` has the arm's 8 links and the force entity, the links within the first three
//   messages the subscription gets (the server sends them to a new subscriber at once; ci of
//   stop 26 subscribed just after the once-a-second send, and 200 states later had none);
// - during a cycle, the movement it was given (`path/demonstrated`, from the demonstration's
//   start to its end) and the executed and desired paths so far;
// - the URDF is served as an asset;
// - every topic docs/foxglove-layout.json names is one the server advertises.
//
// Run: cd dashboard && PHRI=../target/release/phri node tests/foxglove.mjs

import { spawn } from "node:child_process";
import { mkdtempSync, readFileSync, writeFileSync } from "node:fs";
import { createServer } from "node:net";
import { tmpdir } from "node:os";
import { join, resolve } from "node:path";
import wsProtocol from "@foxglove/ws-protocol";
import { WebSocket } from "ws";

const { FoxgloveClient } = wsProtocol;

const PHRI = resolve(process.env.PHRI ?? "../target/release/phri");
const freePort = () =>
  new Promise((ok) => {
    const s = createServer();
    s.listen(0, "127.0.0.1", () => {
      const { port } = s.address();
      s.close(() => ok(port));
    });
  });
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const tmp = mkdtempSync(join(tmpdir(), "phri-foxglove-"));
const [http, zport, fport] = [await freePort(), await freePort(), await freePort()];
writeFileSync(
  join(tmp, "server.toml"),
  `[http]\nlisten = "127.0.0.1:${http}"\n[storage]\ndata_dir = "${tmp}/data"\n[zenoh]\nlisten = ["tcp/127.0.0.1:${zport}"]\n[foxglove]\nlisten = "127.0.0.1:${fport}"\n`,
);
writeFileSync(
  join(tmp, "bridge.toml"),
  `robot = "lwr"\nbackend = "sim"\n[realtime]\npriority = 0\nlock_memory = false\n[zenoh]\nconnect = ["tcp/127.0.0.1:${zport}"]\n`,
);
const TOKEN = "foxglove-test-token-0123456789";
const procs = [
  spawn(PHRI, ["server", "--config", join(tmp, "server.toml")], {
    stdio: "ignore",
    env: { ...process.env, PHRI_TOKEN: TOKEN },
  }),
  spawn(PHRI, ["bridge", "--config", join(tmp, "bridge.toml")], { stdio: "ignore", cwd: tmp }),
];

const results = [];
let failures = 0;
const check = (name, ok, detail) => {
  results.push(`${ok ? "ok  " : "FAIL"} ${name}${ok ? "" : `: ${detail}`}`);
  if (!ok) failures++;
};

// Quaternion helpers: rotate v by q = [x, y, z, w].
const rotate = (q, v) => {
  const [x, y, z, w] = q;
  const t = [2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])];
  return [
    v[0] + w * t[0] + (y * t[2] - z * t[1]),
    v[1] + w * t[1] + (z * t[0] - x * t[2]),
    v[2] + w * t[2] + (x * t[1] - y * t[0]),
  ];
};
const multiply = (a, b) => [
  a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1],
  a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
  a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3],
  a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2],
];
/** The flange position of a FrameTransforms message, chaining from lwr/lwr_link_0. */
function chain(msg) {
  let frame = "lwr/lwr_link_0";
  let p = [0, 0, 0];
  let q = [0, 0, 0, 1];
  const seen = [];
  for (;;) {
    const t = msg.transforms.find((x) => x.parent_frame_id === frame);
    if (!t) break;
    const d = rotate(q, [t.translation.x, t.translation.y, t.translation.z]);
    p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
    q = multiply(q, [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w]);
    frame = t.child_frame_id;
    seen.push(frame);
  }
  return { end: frame, p, seen };
}

let client;
let serverInfo;
// What a handshake from a browser page at `origin` is answered: 101, or the refusal's status.
const handshakeFrom = (origin) =>
  new Promise((ok) => {
    const ws = new WebSocket(`ws://127.0.0.1:${fport}`, ["foxglove.sdk.v1"], { origin });
    ws.on("upgrade", () => ok(101));
    ws.on("open", () => ws.close());
    ws.on("unexpected-response", (_req, res) => ok(res.statusCode));
    ws.on("error", (e) => ok(`error ${e.message}`));
  });
try {
  // The server's Foxglove port answers once the server is up; the robot's channels appear
  // with its first state.
  let channels = [];
  const deadline = Date.now() + 60000;
  for (;;) {
    try {
      client = await new Promise((ok, fail) => {
        const c = new FoxgloveClient({
          // The SDK's server names the v1 protocol `foxglove.sdk.v1` (the app offers it);
          // this client speaks v1 whatever the name, given a compatible subprotocol.
          ws: new WebSocket(`ws://127.0.0.1:${fport}`, ["foxglove.sdk.v1"]),
        });
        // Before anything arrives: the advertisement follows the handshake at once.
        c.on("advertise", (cs) => (channels = channels.concat(cs)));
        c.on("serverInfo", (info) => (serverInfo = info));
        c.on("open", () => ok(c));
        c.on("error", fail);
      });
      break;
    } catch (e) {
      if (Date.now() > deadline) throw new Error(`no Foxglove server on ${fport}: ${e}`);
      await sleep(200);
    }
  }
  // The server creates a robot's channels one by one with its first state, and each is
  // advertised on its own: wait for every one this test uses (CI once looked up the paths
  // after the advertisement of tf but before theirs).
  const wanted = ["state", "tf", "scene", "pose/actual", "pose/desired"].map((w) => `/phri/lwr/${w}`);
  const paths = ["path/actual", "path/desired", "path/demonstrated"].map((w) => `/phri/lwr/${w}`);
  while (!wanted.concat(paths).every((t) => channels.some((c) => c.topic === t))) {
    if (Date.now() > deadline) throw new Error(`channels ${channels.map((c) => c.topic)}`);
    await sleep(100);
  }
  const byTopic = Object.fromEntries(channels.map((c) => [c.topic, c]));
  check(
    "the robot's topics are advertised, JSON with Foxglove's schemas",
    wanted.every((t) => byTopic[t]?.encoding === "json") &&
      byTopic["/phri/lwr/tf"].schemaName === "foxglove.FrameTransforms" &&
      byTopic["/phri/lwr/scene"].schemaName === "foxglove.SceneUpdate" &&
      byTopic["/phri/lwr/pose/actual"].schemaName === "foxglove.PoseInFrame",
    JSON.stringify(channels.map((c) => [c.topic, c.encoding, c.schemaName])),
  );

  // Nothing a client sends can move a robot: the only capability advertised is the assets'
  // fetch (the URDF); no client publishing, services or parameters.
  check(
    "the server advertises fetching assets, and no capability a client could act through",
    JSON.stringify(serverInfo?.capabilities) === JSON.stringify(["assets"]),
    JSON.stringify(serverInfo),
  );
  // A page of another site is refused at the handshake; the Foxglove app's origin passes.
  const foreign = await handshakeFrom("http://evil.example");
  const app = await handshakeFrom("https://app.foxglove.dev");
  check(
    "a foreign page's handshake is refused 403, the app's passes",
    foreign === 403 && app === 101,
    `${foreign}, ${app}`,
  );

  const messages = {};
  const topicOf = new Map();
  for (const t of wanted) {
    topicOf.set(client.subscribe(byTopic[t].id), t);
    messages[t] = [];
  }
  const decoder = new TextDecoder();
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const t = topicOf.get(subscriptionId);
    messages[t].push({ timestamp, msg: JSON.parse(decoder.decode(data)) });
  });
  // The window: until 200 states came (under a second at the default 250 Hz), however long
  // this machine takes; the bridge's time says how long it was.
  for (const end = Date.now() + 30000; messages["/phri/lwr/state"].length < 200 && Date.now() < end;) {
    await sleep(50);
  }

  const states = messages["/phri/lwr/state"];
  const span = states.length > 1 ? states.at(-1).msg.t - states[0].msg.t : 0;
  const rate = span > 0 ? (states.length - 1) / span : 0;
  check(
    `state decodes, each a newer state (${rate.toFixed(0)} Hz of the bridge's time, ${states.length} samples)`,
    states.length >= 200 &&
      states.every((s) => typeof s.msg.seq === "number" && s.msg.q?.length === 7) &&
      states.every((s, i) => i === 0 || s.msg.seq > states[i - 1].msg.seq),
    JSON.stringify(states[0]?.msg).slice(0, 300),
  );

  const tfs = messages["/phri/lwr/tf"];
  const stateAt = new Map(states.map((s) => [s.timestamp, s.msg]));
  let chained = 0;
  let worst = 0;
  let bad = null;
  for (const { timestamp, msg } of tfs) {
    const c = chain(msg);
    if (c.end !== "lwr/flange" || c.seen.length !== 8) {
      bad = c;
      break;
    }
    const s = stateAt.get(timestamp);
    if (s) {
      chained++;
      worst = Math.max(worst, ...c.p.map((v, i) => Math.abs(v - s.p[i])));
    }
  }
  check(
    `every tf chains from lwr/lwr_link_0 to lwr/flange and puts the flange at p (${chained} matched, worst ${(worst * 1e6).toFixed(3)} um)`,
    !bad && tfs.length > 100 && chained > 100 && worst < 1e-6,
    JSON.stringify(bad ?? { tfs: tfs.length, chained, worst }),
  );

  const scenes = messages["/phri/lwr/scene"];
  const entities = new Set(scenes.flatMap(({ msg }) => msg.entities.map((e) => e.id)));
  const links = [...Array(8).keys()].map((i) => `lwr/link_${i}`);
  // A subscriber gets the links with the next state or the one after (a state logged while
  // the subscription was being made may carry the force alone), not a second later.
  const armAt = scenes.findIndex(({ msg }) => msg.entities.some((e) => e.id === "lwr/link_0"));
  check(
    `the scene has the arm's 8 links and the force arrow, the links in message ${armAt + 1} of ${scenes.length}`,
    links.every((l) => entities.has(l)) && entities.has("lwr/force") && armAt >= 0 && armAt < 3,
    [...entities].join(", "),
  );

  const urdf = await new Promise((ok, fail) => {
    client.on("fetchAssetResponse", (r) => ok(r));
    client.fetchAsset("package://phri/urdf/lwr4plus.urdf", 1);
    setTimeout(() => fail(new Error("no fetchAsset answer")), 10000);
  });
  const text = urdf.status === 0 ? decoder.decode(urdf.data) : urdf.error;
  check("the URDF is served as an asset", urdf.status === 0 && text.includes('name="lwr_link_7"'), text);

  // A cycle: the movement it was given and its paths so far appear live.
  const rest = async (method, path, body, type = "application/json") => {
    const r = await fetch(`http://127.0.0.1:${http}/api${path}`, {
      method,
      headers: { Authorization: `Bearer ${TOKEN}`, ...(body ? { "Content-Type": type } : {}) },
      body,
    });
    if (!r.ok) throw new Error(`${method} ${path}: ${r.status} ${await r.text()}`);
    return r.json();
  };
  const [x0, y0, z0] = (await rest("GET", "/robots/lwr")).state.p;
  let csv = "t,x,y,z\n";
  for (let i = 0; i <= 3000; i++) {
    const u = i / 3000;
    const h = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5;
    csv += `${i / 1000},${x0},${y0 + 0.12 * h},${z0 - 0.05 * h}\n`;
  }
  const demo = await rest("POST", "/demonstrations", csv, "text/csv");
  const model = await rest("POST", "/models", JSON.stringify({ demonstration_id: demo.id }));
  for (const t of paths) {
    topicOf.set(client.subscribe(byTopic[t].id), t);
    messages[t] = [];
  }
  await rest("POST", "/robots/lwr/cycles", JSON.stringify({ model_id: model.id }));
  const until = async (what, f, ms = 30000) => {
    const end = Date.now() + ms;
    while (!f()) {
      if (Date.now() > end) throw new Error(`timed out waiting for ${what}`);
      await sleep(100);
    }
  };
  const last = (t) => messages[t].at(-1)?.msg.poses ?? [];
  await until("the cycle's paths", () => last("/phri/lwr/path/actual").length > 20, 30000);
  const shown = last("/phri/lwr/path/demonstrated").map((p) => [p.position.x, p.position.y, p.position.z]);
  const off = (a, b) => Math.max(...a.map((v, i) => Math.abs(v - b[i])));
  check(
    `the movement given and the cycle's paths are drawn live (${shown.length} points demonstrated, ${last("/phri/lwr/path/actual").length} executed)`,
    shown.length >= 290 &&
      off(shown[0], [x0, y0, z0]) < 1e-3 &&
      off(shown.at(-1), [x0, y0 + 0.12, z0 - 0.05]) < 0.01 &&
      last("/phri/lwr/path/desired").length === last("/phri/lwr/path/actual").length,
    JSON.stringify({ first: shown[0], end: shown.at(-1), n: shown.length }),
  );

  const layout = readFileSync(resolve("../docs/foxglove-layout.json"), "utf8");
  const named = [...new Set(layout.match(/\/phri\/lwr\/[a-z_/]+/g) ?? [])].map((t) => t.replace(/\.$/, ""));
  const advertised = new Set(channels.map((c) => c.topic));
  check(
    `docs/foxglove-layout.json names only topics the server advertises (${named.length})`,
    named.length >= 8 && named.every((t) => advertised.has(t)),
    named.filter((t) => !advertised.has(t)).join(", "),
  );
} catch (e) {
  failures++;
  results.push(`FAIL setup: ${e.message}`);
} finally {
  client?.close();
  for (const p of procs) p.kill("SIGTERM");
}
console.log(results.join("\n"));
console.log(`foxglove: ${results.length - failures} passed, ${failures} failed`);
process.exit(failures ? 1 : 0);
