/** The Gains view: the controller's parameters with units and ranges, applied between cycles.
 * Each is edited with the input its type calls for: a number input with its bounds, a
 * checkbox, a choice of laws, the tank's switching kind with its bands. */

import { api, ApiError } from "../api";
import { flatten, GAINS, setPath, SWITCHING, typeset, type Gains, type Meta } from "../gains";
import { el, problem, toast } from "../dom";
import { app } from "../app";
import { loadLimits } from "../robot";

/** An editor of one parameter: its element, and its value (or why the input is not one). */
interface Field {
  node: HTMLElement;
  read(): { value: unknown } | { error: string };
}

function numberInput(name: string, value: number, meta?: Meta): HTMLInputElement {
  return el("input", {
    type: "number",
    name,
    value: String(value),
    step: "any",
    min: meta?.min,
    max: meta?.max,
  }) as HTMLInputElement;
}

/** The number in `input`, or why it is not one. */
function readNumber(input: HTMLInputElement, meta?: Meta): { value: number } | { error: string } {
  const text = input.value.trim();
  // A number input's value is "" for text that is no number.
  if (text === "" || !Number.isFinite(Number(text))) return { error: "not a number" };
  const v = Number(text);
  if (meta?.min !== undefined && v < meta.min)
    return { error: `below ${meta.min}: the range is ${meta.range}` };
  if (meta?.max !== undefined && v > meta.max)
    return { error: `above ${meta.max}: the range is ${meta.range}` };
  return { value: v };
}

/** Marks an input pending while its value differs from the one in effect. */
function pending(input: HTMLInputElement | HTMLSelectElement, original: () => string) {
  const mark = () => input.classList.toggle("pending", current(input) !== original());
  input.addEventListener("input", mark);
  input.addEventListener("change", mark);
}

const current = (input: HTMLInputElement | HTMLSelectElement) =>
  input instanceof HTMLInputElement && input.type === "checkbox" ? String(input.checked) : input.value;

function field(path: string, value: unknown): Field {
  const meta = GAINS[path];
  if (meta?.options && typeof value === "string") {
    const select = el(
      "select",
      { name: path },
      ...meta.options.map((o) => el("option", { value: o, selected: o === value }, o)),
    ) as HTMLSelectElement;
    pending(select, () => value);
    return { node: select, read: () => ({ value: select.value }) };
  }
  if (typeof value === "boolean") {
    const box = el("input", { type: "checkbox", name: path, checked: value }) as HTMLInputElement;
    pending(box, () => String(value));
    return { node: box, read: () => ({ value: box.checked }) };
  }
  if (typeof value === "number") {
    const input = numberInput(path, value, meta);
    pending(input, () => String(value));
    return { node: input, read: () => readNumber(input, meta) };
  }
  if (Array.isArray(value) && value.every((v) => typeof v === "number")) {
    const inputs = value.map((v, i) => {
      const input = numberInput(`${path}.${i}`, v, meta);
      input.classList.add("small");
      pending(input, () => String(v));
      return input;
    });
    return {
      node: el("span", {}, ...inputs),
      read: () => {
        const out: number[] = [];
        for (const input of inputs) {
          const r = readNumber(input, meta);
          if ("error" in r) return r;
          out.push(r.value);
        }
        return { value: out };
      },
    };
  }
  if (path === "tank.switching" && value && typeof value === "object") {
    const v = value as Record<string, unknown>;
    const kind = el(
      "select",
      { name: path },
      ...SWITCHING.kinds.map((k) => el("option", { value: k, selected: k === v.kind }, k)),
    ) as HTMLSelectElement;
    pending(kind, () => String(v.kind));
    const bands = SWITCHING.bands.map((b) => {
      const input = numberInput(
        `${path}.${b.key}`,
        typeof v[b.key] === "number" ? (v[b.key] as number) : b.default,
        {
          unit: b.unit,
          range: typeset(b.range),
          help: b.help,
          min: 0,
        },
      );
      input.classList.add("small");
      input.title = `${b.key} (${b.unit}): ${b.help}`;
      return { key: b.key, input };
    });
    const bandBox = el("span", { class: "bands" }, ...bands.flatMap((b) => [` ${b.key} `, b.input]));
    const shown = () => (bandBox.hidden = kind.value !== "smooth");
    kind.addEventListener("change", shown);
    shown();
    return {
      node: el("span", {}, kind, bandBox),
      read: () => {
        if (kind.value !== "smooth") return { value: { kind: kind.value } };
        const out: Record<string, unknown> = { kind: "smooth" };
        for (const b of bands) {
          const r = readNumber(b.input, { unit: "", range: "> 0", help: "", min: 0 });
          if ("error" in r) return { error: `${b.key}: ${r.error}` };
          out[b.key] = r.value;
        }
        return { value: out };
      },
    };
  }
  // Anything else (a value this page does not know): shown as JSON, read back as JSON.
  const input = el("input", { name: path, value: JSON.stringify(value) }) as HTMLInputElement;
  pending(input, () => JSON.stringify(value));
  return {
    node: input,
    read: () => {
      try {
        return { value: JSON.parse(input.value) };
      } catch {
        return { error: "not valid JSON" };
      }
    },
  };
}

export function gainsView(): HTMLElement {
  const form = el("form", { class: "gains", id: "gains", novalidate: true });
  const status = el("p", { class: "hint", id: "gains-status" }, "loading the robot's gains…");
  let currentGains: Gains | null = null;
  let fields: [string, Field][] = [];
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
    fields = flatten(currentGains).map(([path, value]) => [path, field(path, value)]);
    const rows = fields.map(([path, f]) => {
      const meta = GAINS[path];
      return el(
        "tr",
        {},
        el("td", {}, el("code", {}, path)),
        el("td", {}, f.node),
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
    let bad = false;
    for (const [path, f] of fields) {
      const r = f.read();
      if ("error" in r) {
        form.querySelector(`[data-error="${CSS.escape(path)}"]`)!.textContent = `${path}: ${r.error}`;
        bad = true;
      } else setPath(next, path, r.value);
    }
    if (bad) {
      status.textContent = "nothing was sent: correct the fields marked";
      return;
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
  return el("section", { id: "gains-view" }, el("h2", {}, `gains of ${app.robot || "–"}`), status, form);
}
