/**
 * The live page's connection to `WS /api/v1/sessions/{id}/stream`: connects with the token in the query,
 * hands every message to `onMessage`, sends heartbeats (the session's watchdog pauses it when every controlling
 * client goes silent), reconnects while the session may still be live, and gives up on `end`.
 *
 * Messages from the server: hello {session}, frame, event, state, ack, error, end (backend/api/sessions.py).
 */

export type ConnState = "connecting" | "open" | "lost" | "closed";

export interface StreamOptions {
  url: () => string;
  onMessage: (msg: Record<string, unknown>, raw: string) => void;
  onState: (s: ConnState) => void;
  heartbeatMs?: number;
  /** WebSocket constructor (tests pass a fake) */
  WS?: typeof WebSocket;
}

export class SessionStream {
  private ws: WebSocket | null = null;
  private timer: ReturnType<typeof setInterval> | null = null;
  private retry: ReturnType<typeof setTimeout> | null = null;
  private ended = false;
  private closedByUs = false;
  private nextId = 1;
  state: ConnState = "connecting";
  /** messages received, for the frame-rate figure */
  received = 0;

  constructor(private readonly opts: StreamOptions) {}

  open(): void {
    this.closedByUs = false;
    this.ended = false;
    this.connect();
  }

  private set(s: ConnState): void {
    this.state = s;
    this.opts.onState(s);
  }

  private connect(): void {
    const WS = this.opts.WS ?? WebSocket;
    this.set("connecting");
    let ws: WebSocket;
    try {
      ws = new WS(this.opts.url());
    } catch {
      this.scheduleRetry();
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.set("open");
      this.startHeartbeat();
    };
    ws.onmessage = (ev: MessageEvent) => {
      this.received++;
      const raw = typeof ev.data === "string" ? ev.data : "";
      let msg: Record<string, unknown>;
      try {
        msg = JSON.parse(raw);
      } catch {
        return;
      }
      if (msg.type === "end") this.ended = true;
      this.opts.onMessage(msg, raw);
    };
    ws.onclose = (ev: CloseEvent) => {
      this.stopHeartbeat();
      this.ws = null;
      // 4401: the token was refused; 4404: no such session for this user - retrying will not help
      if (this.closedByUs || this.ended || ev.code === 4401 || ev.code === 4404) {
        this.set("closed");
        return;
      }
      this.set("lost");
      this.scheduleRetry();
    };
    ws.onerror = () => {
      /* onclose follows */
    };
  }

  private scheduleRetry(): void {
    if (this.retry) return;
    this.retry = setTimeout(() => {
      this.retry = null;
      if (!this.closedByUs && !this.ended) this.connect();
    }, 1000);
  }

  private startHeartbeat(): void {
    this.stopHeartbeat();
    this.timer = setInterval(() => this.send({ type: "heartbeat" }), this.opts.heartbeatMs ?? 1000);
  }

  private stopHeartbeat(): void {
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
  }

  get isOpen(): boolean {
    return !!this.ws && this.ws.readyState === 1;
  }

  /** Sends a message; returns its id (acks and errors carry it), or null when the socket is not open. */
  send(msg: Record<string, unknown>): number | null {
    if (!this.ws || this.ws.readyState !== 1) return null;
    const id = this.nextId++;
    this.ws.send(JSON.stringify({ id, ...msg }));
    return id;
  }

  close(): void {
    this.closedByUs = true;
    this.stopHeartbeat();
    if (this.retry) clearTimeout(this.retry);
    this.retry = null;
    this.ws?.close();
    this.ws = null;
    this.set("closed");
  }
}
