// Ravens teleop page: vanilla JS + canvas, no build step.
// Heightmap pixel (row, col): row along +y (down on the canvas), col along +x (right).
// A positive yaw rotates +x towards +y, which on this canvas (y down) is clockwise:
// exactly ctx.rotate(yaw), so the overlay shows the placed object as the env will.
"use strict";

const SCALE = 2;        // canvas pixels per heightmap pixel
const MARGIN = 24;      // grey border around the workspace (clicks there are refused)
const CROP = 64;        // crop side around the pick, heightmap pixels

const canvas = document.getElementById("scene");
const ctx = canvas.getContext("2d");
const $ = (id) => document.getElementById(id);

let st = null;                 // last state from the server
let images = { color: null, height: null };
let imagesKey = "";
let yaw = 0;                   // degrees, multiple of the rotation step
let cursor = null;             // {x, y} canvas coordinates of the mouse
let busy = false;
let discardArmed = 0;
let lastServer = null;
let offline = false;

function showError(msg) {
  const e = $("error");
  if (msg) { e.textContent = msg; e.style.display = "block"; } else { e.textContent = ""; e.style.display = "none"; }
}

function setBusy(b) { busy = b; $("busy").style.display = b ? "block" : "none"; }

function loadImage(url) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => reject(new Error("image " + url));
    img.src = url;
  });
}

async function applyState(s) {
  if (lastServer && s.server !== lastServer) {
    showError("The server was restarted: the episode that was open in this page is lost (saved episodes are safe). Continuing with a new episode.");
  }
  lastServer = s.server;
  st = s;
  const key = s.episode + ":" + s.version;
  if (key !== imagesKey) {
    const q = "?v=" + encodeURIComponent(key);
    const [c, h] = await Promise.all([loadImage("/api/image/color.png" + q), loadImage("/api/image/height.png" + q)]);
    images = { color: c, height: h };
    imagesKey = key;
  }
  $("task").textContent = s.task;
  $("goal").textContent = s.goal;
  $("operator").textContent = s.operator;
  $("seed").textContent = s.seed;
  $("phase").textContent = s.phase + (s.primitive === "push" ? " (push)" : "");
  $("steps").textContent = s.steps + " / " + s.max_steps;
  $("reward").textContent = s.total_reward.toFixed(2);
  $("success").textContent = s.success ? "✔ solved" : "";
  $("barfill").style.width = Math.max(0, Math.min(1, s.total_reward)) * 100 + "%";
  $("saved").textContent = s.saved_this_run;
  $("dataset").textContent = s.dataset_episodes;
  $("message").textContent = s.message;
  $("undo").disabled = s.phase === "saved" || (s.steps === 0 && !s.holding);
  $("save").disabled = s.phase === "saved" || s.steps === 0 || !!s.holding;
  $("discard").disabled = s.phase === "saved";
  $("next").disabled = s.steps > 0 && s.phase !== "saved";
  $("cancel").disabled = !s.holding;
  document.body.dataset.phase = s.phase;
  document.body.dataset.version = key;
  draw();
}

async function api(path, body) {
  setBusy(true);
  try {
    const opts = body === undefined ? {} : {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify(Object.assign({ episode: st ? st.episode : null }, body)),
    };
    let resp;
    try {
      resp = await fetch(path, opts);
    } catch (err) {
      offline = true;
      showError("Cannot reach the server (stopped?). Saved episodes are safe; retrying…");
      return null;
    }
    let data = null;
    try { data = await resp.json(); } catch (err) { data = null; }
    if (!data) { showError("The server answered " + resp.status + " without a readable body."); return null; }
    if (offline) { offline = false; showError(""); }
    if (!data.ok) showError(data.error || ("request refused (" + resp.status + ")"));
    else showError("");
    if (data.state) await applyState(data.state);
    return data;
  } finally {
    setBusy(false);
  }
}

function toPixel(x, y) {
  const col = Math.floor((x - MARGIN) / SCALE), row = Math.floor((y - MARGIN) / SCALE);
  return { row, col };
}

function inside(p) {
  return st && p.row >= 0 && p.col >= 0 && p.row < st.heightmap_shape[0] && p.col < st.heightmap_shape[1];
}

function draw() {
  ctx.fillStyle = "#777";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  if (!st || !images.color) return;
  const img = $("showheight").checked ? images.height : images.color;
  const W = st.heightmap_shape[1] * SCALE, H = st.heightmap_shape[0] * SCALE;
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(img, MARGIN, MARGIN, W, H);
  ctx.strokeStyle = "#222"; ctx.lineWidth = 1;
  ctx.strokeRect(MARGIN - 0.5, MARGIN - 0.5, W + 1, H + 1);
  if (!st.holding) return;
  const [pr, pc] = st.holding;
  const px = MARGIN + (pc + 0.5) * SCALE, py = MARGIN + (pr + 0.5) * SCALE;
  ctx.strokeStyle = "#ff2"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.arc(px, py, 5, 0, 2 * Math.PI); ctx.stroke();
  if (!cursor) return;
  if (st.primitive === "push") {
    ctx.strokeStyle = "#ff2"; ctx.lineWidth = 3;
    ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(cursor.x, cursor.y); ctx.stroke();
    const a = Math.atan2(cursor.y - py, cursor.x - px);
    ctx.beginPath();
    ctx.moveTo(cursor.x, cursor.y);
    ctx.lineTo(cursor.x - 12 * Math.cos(a - 0.4), cursor.y - 12 * Math.sin(a - 0.4));
    ctx.lineTo(cursor.x - 12 * Math.cos(a + 0.4), cursor.y - 12 * Math.sin(a + 0.4));
    ctx.closePath(); ctx.fillStyle = "#ff2"; ctx.fill();
    return;
  }
  // the 64 px crop around the pick, centred on the cursor, turned by yaw, transparent
  const half = CROP / 2;
  ctx.save();
  ctx.translate(cursor.x, cursor.y);
  ctx.rotate(yaw * Math.PI / 180);
  ctx.globalAlpha = 0.6;
  ctx.beginPath(); ctx.rect(-half * SCALE, -half * SCALE, CROP * SCALE, CROP * SCALE); ctx.clip();
  ctx.drawImage(img, pc - half, pr - half, CROP, CROP, -half * SCALE, -half * SCALE, CROP * SCALE, CROP * SCALE);
  ctx.globalAlpha = 1;
  ctx.strokeStyle = "#ff2"; ctx.lineWidth = 1.5;
  ctx.strokeRect(-half * SCALE, -half * SCALE, CROP * SCALE, CROP * SCALE);
  ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(half * SCALE * 0.6, 0); ctx.stroke();   // +x of the crop
  ctx.restore();
}

function rotate(steps) {
  if (!st) return;
  yaw = ((yaw + steps * st.rotation_step_deg + 180) % 360 + 360) % 360 - 180;
  $("yaw").textContent = yaw;
  draw();
}

canvas.addEventListener("mousemove", (ev) => { cursor = { x: ev.offsetX, y: ev.offsetY }; if (st && st.holding) draw(); });
canvas.addEventListener("mouseleave", () => { cursor = null; draw(); });
canvas.addEventListener("wheel", (ev) => {
  if (!st || !st.holding) return;
  ev.preventDefault();
  rotate(ev.deltaY > 0 ? 1 : -1);
}, { passive: false });

canvas.addEventListener("click", async (ev) => {
  canvas.focus();
  if (busy || !st) return;
  const p = toPixel(ev.offsetX, ev.offsetY);
  if (!inside(p)) { showError("That click is outside the workspace: click inside the scene."); return; }
  if (st.phase === "saved") { showError("This episode is saved: press 'Next episode'."); return; }
  if (st.phase === "finished") { showError("The episode is finished: save it, undo the last step or discard it."); return; }
  if (!st.holding) {
    const r = await api("/api/pick", { row: p.row, col: p.col });
    if (r && r.ok) { yaw = 0; $("yaw").textContent = yaw; }
  } else {
    await api("/api/place", { row: p.row, col: p.col, yaw_deg: st.primitive === "push" ? 0 : yaw });
  }
});

document.addEventListener("keydown", (ev) => {
  if (ev.target && ev.target.tagName === "INPUT" && ev.target.type !== "checkbox") return;
  const k = ev.key.toLowerCase();
  if (k === "q" || ev.key === "ArrowLeft") { rotate(-1); ev.preventDefault(); }
  else if (k === "e" || ev.key === "ArrowRight") { rotate(1); ev.preventDefault(); }
  else if (ev.key === "Escape") { if (st && st.holding && !busy) api("/api/cancel", {}); }
  else if (k === "h") { $("showheight").checked = !$("showheight").checked; draw(); }
  else if (k === "z" && (ev.ctrlKey || ev.metaKey)) { if (!busy) api("/api/undo", {}); ev.preventDefault(); }
});

$("showheight").addEventListener("change", draw);
$("cancel").addEventListener("click", () => { if (!busy) api("/api/cancel", {}); });
$("undo").addEventListener("click", () => { if (!busy) api("/api/undo", {}); });
$("save").addEventListener("click", () => { if (!busy) api("/api/save", {}); });
$("next").addEventListener("click", () => { if (!busy) { yaw = 0; $("yaw").textContent = 0; api("/api/next", {}); } });
$("discard").addEventListener("click", () => {
  if (busy) return;
  const now = Date.now();
  if (st && st.steps > 0 && now - discardArmed > 4000) {   // two clicks for an episode with steps
    discardArmed = now;
    $("discard").textContent = "Click again to discard";
    setTimeout(() => { $("discard").textContent = "Discard episode"; }, 4000);
    return;
  }
  discardArmed = 0;
  $("discard").textContent = "Discard episode";
  yaw = 0; $("yaw").textContent = 0;
  api("/api/discard", {});
});

// keep in step with the server: refresh now, and poll while it is unreachable
async function refresh() { await api("/api/state"); }
setInterval(() => { if (offline && !busy) refresh(); }, 2000);
refresh();
