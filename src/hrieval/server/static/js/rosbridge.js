// A small rosbridge v2 client (JSON over WebSocket), shared by the phone app and the dashboard.
//
//   const ros = new Ros();
//   ros.connect("ws://127.0.0.1:9090");
//   ros.subscribe("/hrieval/plan_metrics", "std_msgs/String", (msg) => ...);
//   ros.publish("/huro_app_circle", "std_msgs/Bool", { data: true });
//   const values = await ros.callService("/hrieval/campaigns", {});
//
// Subscriptions and advertisements survive reconnects: they are sent again on every new connection.
// Events (ros.addEventListener): "state" with detail {state: "connecting"|"open"|"closed", url, error}.

const RETRY_MIN_MS = 500;
const RETRY_MAX_MS = 8000;

export class Ros extends EventTarget {
  constructor() {
    super();
    this.url = "";
    this.state = "closed";
    this._ws = null;
    this._nextId = 1;
    this._subs = new Map(); // topic -> {type, callbacks: Set, id}
    this._adverts = new Map(); // topic -> type
    this._calls = new Map(); // id -> {resolve, reject, timer}
    this._retryMs = RETRY_MIN_MS;
    this._retryTimer = null;
    this._wanted = false;
  }

  /** Open (or re-open) the connection to `url` (ws:// or wss://); reconnects until close(). */
  connect(url) {
    this.close();
    this.url = url;
    this._wanted = true;
    this._retryMs = RETRY_MIN_MS;
    this._open();
  }

  /** Close the connection and stop reconnecting; pending service calls fail. */
  close() {
    this._wanted = false;
    clearTimeout(this._retryTimer);
    if (this._ws) {
      const ws = this._ws;
      this._ws = null;
      ws.onclose = ws.onerror = ws.onmessage = ws.onopen = null;
      ws.close();
    }
    this._failCalls("connection closed");
    this._setState("closed");
  }

  get connected() {
    return this.state === "open";
  }

  /** Call `callback(msg)` for every message on `topic`; returns a function that unsubscribes. */
  subscribe(topic, type, callback, options = {}) {
    let sub = this._subs.get(topic);
    if (!sub) {
      sub = { type, options, callbacks: new Set(), id: `sub:${topic}:${this._nextId++}` };
      this._subs.set(topic, sub);
      this._sendSubscribe(topic, sub);
    }
    sub.callbacks.add(callback);
    return () => {
      sub.callbacks.delete(callback);
      if (sub.callbacks.size === 0 && this._subs.get(topic) === sub) {
        this._subs.delete(topic);
        this._send({ op: "unsubscribe", topic, id: sub.id });
      }
    };
  }

  /** Declare that this client publishes `topic` (done by publish() on first use). */
  advertise(topic, type) {
    if (this._adverts.get(topic) === type) return;
    this._adverts.set(topic, type);
    this._send({ op: "advertise", topic, type, id: `adv:${topic}` });
  }

  /** Publish `msg` on `topic`; returns false when not connected (the message is not queued). */
  publish(topic, type, msg) {
    this.advertise(topic, type);
    return this._send({ op: "publish", topic, msg });
  }

  /** Call a service; resolves with the response `values`, rejects with the service's error text. */
  callService(service, args = {}, { timeoutMs = 10000 } = {}) {
    return new Promise((resolve, reject) => {
      const id = `call:${service}:${this._nextId++}`;
      const timer = setTimeout(() => {
        this._calls.delete(id);
        reject(new Error(`service ${service} timed out after ${timeoutMs} ms`));
      }, timeoutMs);
      this._calls.set(id, { resolve, reject, timer });
      if (!this._send({ op: "call_service", service, args, id })) {
        clearTimeout(timer);
        this._calls.delete(id);
        reject(new Error(`not connected (service ${service})`));
      }
    });
  }

  // --- internals -----------------------------------------------------------------------------------

  _open() {
    this._setState("connecting");
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch (err) {
      this._setState("closed", String(err.message || err));
      this._scheduleRetry();
      return;
    }
    this._ws = ws;
    ws.onopen = () => {
      this._retryMs = RETRY_MIN_MS;
      this._setState("open");
      for (const [topic, type] of this._adverts) this._send({ op: "advertise", topic, type, id: `adv:${topic}` });
      for (const [topic, sub] of this._subs) this._sendSubscribe(topic, sub);
    };
    ws.onmessage = (event) => this._receive(event.data);
    ws.onerror = () => {}; // the close event that follows carries the outcome
    ws.onclose = (event) => {
      this._ws = null;
      this._failCalls("connection lost");
      const why = event.code === 1000 ? "" : `connection closed (code ${event.code})`;
      this._setState("closed", why);
      this._scheduleRetry();
    };
  }

  _scheduleRetry() {
    if (!this._wanted) return;
    clearTimeout(this._retryTimer);
    this._retryTimer = setTimeout(() => this._wanted && this._open(), this._retryMs);
    this._retryMs = Math.min(RETRY_MAX_MS, this._retryMs * 2);
  }

  _sendSubscribe(topic, sub) {
    this._send({ op: "subscribe", topic, type: sub.type, id: sub.id, ...sub.options });
  }

  _send(frame) {
    if (!this._ws || this._ws.readyState !== WebSocket.OPEN) return false;
    this._ws.send(JSON.stringify(frame));
    return true;
  }

  _receive(data) {
    if (typeof data !== "string") return; // binary frames only come with cbor compression, never asked for
    let frame;
    try {
      frame = JSON.parse(data);
    } catch {
      return;
    }
    if (frame.op === "publish") {
      const sub = this._subs.get(frame.topic);
      if (!sub) return;
      for (const callback of [...sub.callbacks]) {
        try {
          callback(frame.msg);
        } catch (err) {
          console.warn(`callback for ${frame.topic} failed:`, err);
        }
      }
    } else if (frame.op === "service_response") {
      const call = this._calls.get(frame.id);
      if (!call) return;
      this._calls.delete(frame.id);
      clearTimeout(call.timer);
      if (frame.result === false) call.reject(new Error(String(frame.values)));
      else call.resolve(frame.values ?? {});
    } else if (frame.op === "status" && frame.level === "error") {
      this.dispatchEvent(new CustomEvent("status", { detail: frame }));
    }
  }

  _failCalls(reason) {
    for (const call of this._calls.values()) {
      clearTimeout(call.timer);
      call.reject(new Error(reason));
    }
    this._calls.clear();
  }

  _setState(state, error = "") {
    this.state = state;
    this.dispatchEvent(new CustomEvent("state", { detail: { state, url: this.url, error } }));
  }
}

/**
 * The WebSocket URL for a server address typed by a person: "host:port", "ws://host:port" or
 * "http://host:port/..." all work; `token` (if any) is appended as ?token=.
 */
export function websocketUrl(address, token = "") {
  let text = String(address || "").trim();
  if (!text) text = location.host;
  if (/^https?:\/\//i.test(text)) text = text.replace(/^http/i, "ws");
  if (!/^wss?:\/\//i.test(text)) text = `${location.protocol === "https:" ? "wss" : "ws"}://${text}`;
  const url = new URL(text);
  url.pathname = "/";
  url.search = "";
  url.hash = "";
  if (token) url.searchParams.set("token", token);
  return url.toString();
}

/** The access token given to this page as ?token=, or "". */
export function pageToken() {
  return new URLSearchParams(location.search).get("token") || "";
}
