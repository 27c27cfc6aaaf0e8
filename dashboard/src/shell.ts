/** The tabs: which view is shown, and leaving one. */

import { $ } from "./dom";

let views: Record<string, () => HTMLElement> = {};
/** The view on screen. */
export let current = "live";
let teardown: (() => void) | null = null;

/** The views, by tab name. */
export function register(all: Record<string, () => HTMLElement>) {
  views = all;
}

/** What the view on screen does when it is left (stop its timers, free its charts). */
export function onLeave(f: () => void) {
  teardown = f;
}

export function show(name: string) {
  current = name;
  teardown?.();
  teardown = null;
  for (const b of $("tabs").children) b.classList.toggle("active", (b as HTMLElement).dataset.view === name);
  $("view").replaceChildren(views[name]());
}
