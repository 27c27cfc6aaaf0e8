// Renders openapi.json with no external script: works offline.
fetch("openapi.json").then(r => r.json()).then(doc => {
  document.getElementById("title").textContent = doc.info.title + " " + doc.info.version;
  document.getElementById("desc").textContent = doc.info.description || "";
  const byTag = {};
  for (const [path, item] of Object.entries(doc.paths)) {
    for (const [method, op] of Object.entries(item)) {
      const tag = (op.tags || ["other"])[0];
      (byTag[tag] = byTag[tag] || []).push({ path, method, op });
    }
  }
  const root = document.getElementById("ops");
  root.textContent = "";
  const esc = s => String(s).replace(/[&<>]/g, c => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;" }[c]));
  for (const [tag, ops] of Object.entries(byTag)) {
    const h = document.createElement("h2"); h.textContent = tag; root.appendChild(h);
    for (const { path, method, op } of ops) {
      const d = document.createElement("details");
      const locked = op.security ? ' <span class="lock" title="needs the bearer token">&#128274;</span>' : "";
      d.innerHTML = `<summary><span class="m ${method}">${method.toUpperCase()}</span><code>${esc(path)}</code> ${esc(op.summary || "")}${locked}</summary>` +
        `<p>${esc(op.description || "")}</p>` +
        (op.parameters ? `<p><b>Parameters</b></p><pre>${esc(JSON.stringify(op.parameters, null, 2))}</pre>` : "") +
        (op.requestBody ? `<p><b>Request body</b></p><pre>${esc(JSON.stringify(op.requestBody, null, 2))}</pre>` : "") +
        `<p><b>Responses</b></p><pre>${esc(JSON.stringify(op.responses, null, 2))}</pre>`;
      root.appendChild(d);
    }
  }
  const h = document.createElement("h2"); h.textContent = "schemas"; root.appendChild(h);
  const pre = document.createElement("pre");
  pre.textContent = JSON.stringify((doc.components || {}).schemas || {}, null, 2);
  root.appendChild(pre);
}).catch(e => { document.getElementById("ops").textContent = "cannot load openapi.json: " + e; });
