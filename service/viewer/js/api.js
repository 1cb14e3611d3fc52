// The API client: the key (asked once, kept in sessionStorage) and JSON/blob calls.
const KEY = "mocap-api-key";

export function apiKey() {
  return sessionStorage.getItem(KEY);
}

export function askKey() {
  const dialog = document.getElementById("key-dialog");
  const input = document.getElementById("key-input");
  return new Promise((resolve) => {
    dialog.addEventListener("close", () => {
      const key = input.value.trim();
      if (key) sessionStorage.setItem(KEY, key);
      resolve(key);
    }, { once: true });
    input.value = "";
    dialog.showModal();
  });
}

export function forgetKey() {
  sessionStorage.removeItem(KEY);
}

export function status(text) {
  document.getElementById("status").textContent = text || "";
}

export class ApiError extends Error {
  constructor(status, kind, detail) {
    super(`${status} ${kind}: ${typeof detail === "string" ? detail : JSON.stringify(detail)}`);
    this.status = status;
    this.kind = kind;
  }
}

async function call(path, options = {}) {
  let key = apiKey() || (await askKey());
  const headers = { ...(options.headers || {}), "X-API-Key": key };
  let response = await fetch(path, { ...options, headers });
  if (response.status === 401) {
    forgetKey();
    key = await askKey();
    response = await fetch(path, { ...options, headers: { ...headers, "X-API-Key": key } });
  }
  if (!response.ok) {
    let body = {};
    try { body = await response.json(); } catch { /* not JSON */ }
    const error = new ApiError(response.status, body.error || "HTTPError", body.detail || response.statusText);
    status(error.message);
    throw error;
  }
  return response;
}

export async function getJSON(path) {
  return (await call(path)).json();
}

export async function postJSON(path, body) {
  const response = await call(path, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  return response.json();
}

export async function postFile(path, file, field = "file") {
  const form = new FormData();
  form.append(field, file, file.name);
  return (await call(path, { method: "POST", body: form })).json();
}

export async function postFiles(path, files) {
  const form = new FormData();
  for (const file of files) form.append("files", file, file.name);
  return (await call(path, { method: "POST", body: form })).json();
}

export async function getBlob(path) {
  return (await call(path)).blob();
}

export function saveBlob(blob, name) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

export async function download(path, name) {
  saveBlob(await getBlob(path), name);
}

export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [name, value] of Object.entries(attrs)) {
    if (name.startsWith("on")) node.addEventListener(name.slice(2), value);
    else if (value !== undefined && value !== null) node.setAttribute(name, value);
  }
  node.append(...children.filter((c) => c !== null && c !== undefined));
  return node;
}
