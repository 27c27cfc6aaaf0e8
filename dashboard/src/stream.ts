/** The robot's live stream (`/api/robots/{id}/stream`): decoding, reconnection, staleness. */

import type { Event, HealthReport, Sample, StreamMessage } from "./contract";

/** One state sample: the contract's `Sample` (generated from the Rust types). */
export type State = Sample;

/** One message of the stream: the contract's `StreamMessage`. */
export type Message = StreamMessage;

/** Parses one stream message; `null` (never an exception) for anything malformed. */
export function decode(text: string): Message | null {
  // eslint-disable-next-line @typescript-eslint/no-explicit-any -- untrusted JSON, checked field by field below
  let m: any;
  try {
    m = JSON.parse(text);
  } catch {
    return null;
  }
  if (!m || typeof m !== "object" || typeof m.data !== "object" || m.data === null) return null;
  if (m.type === "state") {
    const d = m.data;
    const vec = (v: unknown) => Array.isArray(v) && v.length === 3 && v.every((c) => typeof c === "number");
    if (typeof d.seq !== "number" || typeof d.t !== "number" || typeof d.mode !== "string") return null;
    for (const k of ["p", "p_d", "f_ext"]) if (!vec(d[k])) return null;
    return { type: "state", data: d as State };
  }
  if (m.type === "health") return { type: "health", data: m.data as HealthReport };
  if (m.type === "event" && typeof m.data.event === "string") return { type: "event", data: m.data as Event };
  return null;
}

export type Status = "connecting" | "live" | "stale" | "reconnecting";

/** A WebSocket that reconnects with back-off and says when its data is stale. */
export class RobotStream {
  private ws: WebSocket | null = null;
  private closed = false;
  private retry = 250;
  private lastMessage = 0;
  private timer: number | undefined;
  status: Status = "connecting";

  constructor(
    private url: () => Promise<string>,
    private onMessage: (m: Message) => void,
    private onStatus: (s: Status) => void,
    private staleAfterMs = 1000,
  ) {
    this.connect();
    this.timer = window.setInterval(() => this.checkStale(), 250);
  }

  private setStatus(s: Status) {
    if (s !== this.status) {
      this.status = s;
      this.onStatus(s);
    }
  }

  private connect() {
    if (this.closed) return;
    this.url().then(
      (url) => this.open(url),
      () => this.reconnect(),
    );
  }

  private reconnect() {
    if (this.closed) return;
    this.setStatus("reconnecting");
    window.setTimeout(() => this.connect(), this.retry);
    this.retry = Math.min(this.retry * 2, 4000);
  }

  private open(url: string) {
    if (this.closed) return;
    const ws = new WebSocket(url);
    this.ws = ws;
    ws.onopen = () => {
      this.retry = 250;
    };
    ws.onmessage = (e) => {
      const m = decode(String(e.data));
      if (!m) return;
      this.lastMessage = performance.now();
      if (m.type === "state") this.setStatus("live");
      this.onMessage(m);
    };
    ws.onclose = () => this.reconnect();
  }

  private checkStale() {
    if (this.status === "live" && performance.now() - this.lastMessage > this.staleAfterMs) {
      this.setStatus("stale");
    }
  }

  close() {
    this.closed = true;
    window.clearInterval(this.timer);
    this.ws?.close();
  }
}
