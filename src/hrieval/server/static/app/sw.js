// Service worker of the phone app: keeps the app shell so the app opens (and installs) without the
// network. Network first, so a running server always serves the newest files; the cache is the fallback.
// The rosbridge WebSocket is never touched here.

const CACHE = "hrieval-app-v1";
const SHELL = [
  "/app/",
  "/app/app.js",
  "/app/app.css",
  "/app/exercises.js",
  "/app/progress.js",
  "/app/manifest.webmanifest",
  "/app/icons/icon-180.png",
  "/app/icons/icon-192.png",
  "/app/icons/icon-512.png",
  "/js/rosbridge.js",
  "/js/metrics.js",
  "/css/base.css",
];

self.addEventListener("install", (event) => {
  event.waitUntil(
    caches.open(CACHE).then((cache) => cache.addAll(SHELL)).then(() => self.skipWaiting()),
  );
});

self.addEventListener("activate", (event) => {
  event.waitUntil(
    caches.keys()
      .then((keys) => Promise.all(keys.filter((k) => k !== CACHE).map((k) => caches.delete(k))))
      .then(() => self.clients.claim()),
  );
});

self.addEventListener("fetch", (event) => {
  const request = event.request;
  const url = new URL(request.url);
  if (request.method !== "GET" || url.origin !== self.location.origin) return;
  const shellPath = url.pathname === "/app" || url.pathname === "/app/index.html" ? "/app/" : url.pathname;
  if (!SHELL.includes(shellPath)) return;
  event.respondWith(
    fetch(request)
      .then((response) => {
        if (response.ok) {
          const copy = response.clone();
          caches.open(CACHE).then((cache) => cache.put(shellPath, copy));
          return response;
        }
        // e.g. 401 when the access-token cookie is gone: the cached shell still starts the app
        return caches.match(shellPath).then((cached) => cached || response);
      })
      .catch(() => caches.match(shellPath).then((cached) => cached || Response.error())),
  );
});
