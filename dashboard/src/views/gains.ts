/** The Gains view: the controller's parameters with units and ranges, applied between cycles. */

import { api, ApiError } from "../api";
import { flatten, GAINS, parseValue, setPath, type Gains } from "../gains";
import { el, problem, toast } from "../dom";
import { app } from "../app";
import { loadLimits } from "../robot";

export function gainsView(): HTMLElement {
  const form = el("form", { class: "gains", id: "gains" });
  const status = el("p", { class: "hint" }, "loading the robot's gains…");
  let currentGains: Gains | null = null;
  const load = async () => {
    try {
      currentGains = await api<Gains>("GET", `/robots/${app.robot}/gains`);
      render();
      status.textContent = "current values; change a field to make it pending, then apply";
    } catch (e) {
      status.textContent = `cannot read the gains: ${problem(e)}`;
    }
  };
  const render = () => {
    const rows = flatten(currentGains).map(([path, value]) => {
      const meta = GAINS[path];
      const input = el("input", {
        name: path,
        value: typeof value === "object" ? JSON.stringify(value) : String(value),
      }) as HTMLInputElement;
      input.oninput = () =>
        input.classList.toggle(
          "pending",
          input.value !== (typeof value === "object" ? JSON.stringify(value) : String(value)),
        );
      return el(
        "tr",
        {},
        el("td", {}, el("code", {}, path)),
        el("td", {}, input),
        el("td", {}, meta?.unit ?? ""),
        el("td", { class: "hint" }, meta ? `${meta.range}: ${meta.help}` : ""),
        el("td", { class: "err", "data-error": path }),
      );
    });
    form.replaceChildren(
      el(
        "table",
        {},
        el(
          "tr",
          {},
          el("th", {}, "parameter"),
          el("th", {}, "value"),
          el("th", {}, "unit"),
          el("th", {}, "range"),
          el("th", {}),
        ),
        ...rows,
      ),
      el("button", { type: "submit", id: "apply" }, "apply"),
    );
  };
  form.onsubmit = async (ev) => {
    ev.preventDefault();
    form.querySelectorAll("[data-error]").forEach((c) => (c.textContent = ""));
    if (!currentGains) return;
    const next = structuredClone(currentGains);
    for (const input of form.querySelectorAll("input")) {
      const cur = flatten(currentGains).find(([p]) => p === input.name)?.[1];
      const v = parseValue(input.value, cur);
      if (v === undefined) {
        form.querySelector(`[data-error="${CSS.escape(input.name)}"]`)!.textContent = "not a valid value";
        return;
      }
      setPath(next, input.name, v);
    }
    try {
      currentGains = await api<Gains>("PUT", `/robots/${app.robot}/gains`, next);
      render();
      status.textContent = "applied; the bridge answered the values in effect";
      toast("gains applied");
      loadLimits();
    } catch (e) {
      const field = e instanceof ApiError ? e.field : undefined;
      const cell = field ? form.querySelector(`[data-error="${CSS.escape(field)}"]`) : null;
      if (cell) cell.textContent = problem(e);
      else status.textContent = problem(e);
    }
  };
  load();
  return el("section", {}, el("h2", {}, `gains of ${app.robot || "–"}`), status, form);
}

// ---- demonstrations and models
