// The person's progress, kept on the phone (localStorage): one record per exercise session.

const KEY = "hrieval.app.progress.v1";
const MAX_SESSIONS = 200;

export class Progress {
  constructor(storage = window.localStorage) {
    this.storage = storage;
    this.sessions = this._load();
    this.current = null;
  }

  /** Begin a session of `exercise` (an id); a previous unfinished session is closed first. */
  start(exercise) {
    this.finish();
    this.current = { exercise, start: Date.now(), end: Date.now(), reps: 0 };
    return this.current;
  }

  /** Count one repetition in the current session (saved at once). */
  addRep() {
    if (!this.current) return 0;
    this.current.reps += 1;
    this.current.end = Date.now();
    if (!this.sessions.includes(this.current)) this.sessions.push(this.current);
    this._save();
    return this.current.reps;
  }

  /** Close the current session (sessions without a repetition are not kept). */
  finish() {
    this.current = null;
  }

  /** {today, total, sessions, best} repetitions of `exercise` (all exercises when omitted). */
  summary(exercise) {
    const mine = this.sessions.filter((s) => !exercise || s.exercise === exercise);
    const midnight = new Date();
    midnight.setHours(0, 0, 0, 0);
    const sum = (list) => list.reduce((n, s) => n + s.reps, 0);
    return {
      today: sum(mine.filter((s) => s.end >= midnight.getTime())),
      total: sum(mine),
      sessions: mine.length,
      best: mine.reduce((m, s) => Math.max(m, s.reps), 0),
    };
  }

  /** The last `n` sessions of `exercise`, newest first. */
  recent(exercise, n = 5) {
    return this.sessions.filter((s) => s.exercise === exercise).slice(-n).reverse();
  }

  _load() {
    try {
      const value = JSON.parse(this.storage.getItem(KEY) || "[]");
      return Array.isArray(value) ? value.filter((s) => s && typeof s.reps === "number") : [];
    } catch {
      return [];
    }
  }

  _save() {
    if (this.sessions.length > MAX_SESSIONS) this.sessions = this.sessions.slice(-MAX_SESSIONS);
    try {
      this.storage.setItem(KEY, JSON.stringify(this.sessions));
    } catch {
      // storage full or disabled (private mode): progress then lasts for this page only
    }
  }
}
