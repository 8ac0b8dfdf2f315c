// The grasp-planner viewer: a stored mesh, the fixed fingertips, and where the n-th finger can go.
//
// It only talks to the REST API (relative URLs, so it works behind a path prefix):
//   GET  v1/meshes/{id} and v1/meshes/{id}/geometry   the mesh's summary and cleaned arrays
//   POST v1/meshes?format=..&units=..                  a dropped or chosen file
//   POST v1/plan (return_heatmap: true)                 grasps and the per-vertex states
//   POST v1/force-closure                               epsilon of an inspected vertex
//   POST v1/forces                                      the selected grasp's contact forces
//                                                       holding the Load panel's mass
//   GET  v1/hands/{id}, POST v1/hands/{id}/shapes       a hand's fingers; its collision shapes
//                                                       posed (the server's FK, object frame)
//   GET  viewer/demo-hand                               the demo hand's pose on the demo mesh
// A service with tokens (GRASP_API_TOKENS) answers 401: the page then asks for a token, keeps it
// in sessionStorage (this tab only, gone when it closes) and sends it as `Authorization: Bearer`.
// The heatmap colours are the server's (the legend of the plan's `heatmap`, the same rules as
// the PLY export of planner/pipeline/export.py); nothing numerical is re-derived here.
// Units: metres in the object frame (z up); lengths are shown in millimetres.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const $ = (sel) => document.querySelector(sel);
const NEUTRAL = [205, 208, 214]; // the mesh before a plan
const FIXED_RGB = [0, 90, 255];
const GRASP_RGB = [255, 0, 200];
const HAND_RGB = [236, 150, 60]; // the hand's links
const HAND_NTH_RGB = [200, 60, 190]; // the n-th finger's links
const FORCE_RGB = [110, 40, 220]; // the contact-force arrows (unlit, drawn over the object)
const FORCE_SHARE = 0.3; // the largest arrow's length over the object's bounding-box diagonal
const MAX_LABELS = 20;
const PARAMS = [
  "friction", "cone_edges", "finger_radius", "finger_length", "clearance", "table", "top_k",
  "method", "friction_model", "rank_by", "candidates", "samples", "seed",
];

const LOAD_PARAMS = ["mass", "max_force"]; // the Load panel (address: the same names)

// ------------------------------------------------------------------------------------ state

const state = {
  meshId: null,
  summary: null,
  geometry: null, // {vertices: Float64Array (3V), faces: Uint32Array (3F), count}
  contacts: [], // {position: [x,y,z], normal: [..] | null, shown: [..] normal for drawing}
  plan: null, // the POST /v1/plan document
  request: null, // the body that produced it
  vertexColours: null, // Uint8Array (3V), sRGB, what the mesh shows
  selected: null, // {kind: "grasp", index} | {kind: "vertex", index}
  inspect: null, // the /v1/force-closure answer for the inspected vertex
  mode: "place",
  status: "loading",
  error: null,
  busy: 0,
  requestSeq: 0,
  // the hand panel: `info` is GET v1/hands/{id}; `posed` what is drawn: {key, id, joints,
  // grasp (rank or null), doc (the shapes document)}; `drawn()` on window.viewer reads the scene
  hand: { on: false, info: null, posed: null, seq: 0 },
  // whole grasps of the hand (POST /v1/grasps with `hand`): {doc, request}; `synthMode` while
  // the hand panel synthesises instead of planning (the Synthesise button, `synthesize=N`)
  synth: null,
  synthMode: false,
  // the Load panel's answer for the selected grasp: {key, body, grasp (rank), pending | doc |
  // error, scale (m per N, with doc)}; null without a mass or a selected grasp
  forces: null,
  forcesSeq: 0,
};

function setStatus(s) {
  state.status = s;
  document.body.dataset.state = s;
}

// ---------------------------------------------------------------------------------- the API

class ApiError extends Error {
  constructor(problem) {
    super(problem.detail || problem.title);
    this.problem = problem;
  }
}

// The token of a service that needs one: this tab's only (sessionStorage), never in the address.
const TOKEN_KEY = "grasp-planner.token";

function storedToken() {
  try {
    return sessionStorage.getItem(TOKEN_KEY);
  } catch (exc) {
    return null; // storage disabled: the token lives as long as the page
  }
}

let pageToken = null;
function currentToken() {
  return storedToken() || pageToken;
}

function keepToken(token) {
  pageToken = token;
  try {
    if (token) sessionStorage.setItem(TOKEN_KEY, token);
    else sessionStorage.removeItem(TOKEN_KEY);
  } catch (exc) {
    // storage disabled: pageToken holds it
  }
  $("#access").hidden = !token;
}

// One prompt at a time: requests that meet a 401 meanwhile wait for the same answer.
let asking = null;
function askToken(problem, refused) {
  if (asking) return asking;
  const dialog = $("#auth");
  const input = $("#auth-token");
  $("#auth-detail").textContent = refused
    ? `That token was refused: ${problem.detail || problem.title}`
    : problem.detail || "This service needs a token.";
  input.value = "";
  asking = new Promise((resolve) => {
    const done = (value) => {
      $("#auth-form").onsubmit = null;
      $("#auth-cancel").onclick = null;
      dialog.oncancel = null;
      dialog.close();
      resolve(value);
    };
    $("#auth-form").onsubmit = (e) => {
      e.preventDefault();
      const value = input.value.trim();
      if (value) done(value);
    };
    $("#auth-cancel").onclick = () => done(null);
    dialog.oncancel = (e) => {
      e.preventDefault();
      done(null);
    };
    dialog.showModal();
    input.focus();
  }).finally(() => {
    asking = null;
  });
  return asking;
}

async function readBody(response) {
  const type = response.headers.get("content-type") || "";
  if (type.includes("json")) {
    try {
      return await response.json();
    } catch (exc) {
      return null;
    }
  }
  return response.text();
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

async function api(path, options = {}) {
  let response;
  for (let limited = 0; ; ) {
    const token = currentToken();
    const headers = new Headers(options.headers || {});
    if (token) headers.set("authorization", `Bearer ${token}`);
    try {
      response = await fetch(path, { ...options, headers });
    } catch (exc) {
      throw new ApiError({ title: "The service did not answer", detail: String(exc), status: 0 });
    }
    if (response.status === 429 && limited < 5) {
      // this client (the token, or this machine) has too many requests going: wait as told
      limited++;
      await sleep(1000 * (Number(response.headers.get("retry-after")) || 1));
      continue;
    }
    if (response.status !== 401) break;
    const problem = (await readBody(response)) || { title: "Unauthorized", status: 401 };
    if (currentToken() && currentToken() !== token) continue; // another request got a new one
    const fresh = await askToken(problem, Boolean(token));
    if (!fresh) {
      if (token) keepToken(null); // refused, and no other one given
      throw new ApiError(typeof problem === "object" ? problem : { title: "Unauthorized", detail: String(problem), status: 401 });
    }
    keepToken(fresh);
  }
  const body = await readBody(response);
  if (!response.ok) {
    if (body && typeof body === "object" && body.detail) throw new ApiError(body);
    const text = typeof body === "string" ? body.slice(0, 300) : "";
    throw new ApiError({
      title: `HTTP ${response.status} ${response.statusText}`,
      detail: text || `${options.method || "GET"} ${path} failed`,
      status: response.status,
    });
  }
  return body;
}

function showError(exc, context) {
  const p = exc instanceof ApiError ? exc.problem : { title: "Error", detail: String(exc) };
  state.error = { ...p, context };
  const box = $("#error");
  box.hidden = false;
  const status = p.status ? ` (HTTP ${p.status})` : "";
  box.querySelector(".title").textContent = `${context}: ${p.title || "failed"}${status}`;
  box.querySelector(".detail").textContent = p.detail || "";
  markField(p.field);
  setStatus("error");
}

function clearError() {
  state.error = null;
  $("#error").hidden = true;
  markField(null);
}

function markField(field) {
  for (const el of document.querySelectorAll(".bad")) el.classList.remove("bad");
  if (!field) return;
  if (field.startsWith("forces.")) field = field.slice(7); // POST v1/forces: as the plan's
  const loadName = field.startsWith("load") ? "mass" : field.startsWith("max_force") ? "max_force" : null;
  if (loadName) {
    $(`#load [name="${loadName}"]`).closest("label").classList.add("bad");
    return;
  }
  const m = /^contacts\[(\d+)\]/.exec(field);
  if (m) {
    const li = $("#contacts").children[Number(m[1])];
    if (li) li.classList.add("bad");
    return;
  }
  if (field.startsWith("hand")) {
    const sub = field.split(/[.[]/)[1] || "";
    const id = { wrist: sub === "wrist" && /quaternion/.test(field) ? "hand-quaternion" : "hand-position",
      joints: "hand-joints", finger: "hand-finger", id: "hand-id" }[sub] || "hand-joints";
    const el = $(`#${id}`);
    if (el) el.closest("label").classList.add("bad");
    return;
  }
  const aliases = { obstacles: "table", "candidates.count": "samples", "candidates.seed": "seed" };
  const name = field.startsWith("finger.")
    ? `finger_${field.slice(7)}`
    : aliases[field] || aliases[field.split(/[.[]/)[0]] || field.split(/[.[]/)[0];
  const input = $(`#params [name="${name}"]`);
  if (input) input.closest("label").classList.add("bad");
}

function busy(on, text) {
  state.busy += on ? 1 : -1;
  $("#busy").hidden = state.busy <= 0;
  if (on) $("#busy").textContent = text;
  $("#plan").disabled = state.busy > 0;
}

// -------------------------------------------------------------------------------- the scene

const canvas = $("#canvas");
let renderer;
try {
  renderer = new THREE.WebGLRenderer({ canvas, antialias: true, alpha: true, preserveDrawingBuffer: true });
} catch (exc) {
  showError(new ApiError({ title: "No WebGL", detail: `this browser cannot draw 3D: ${exc.message || exc}` }), "Viewer");
  throw exc;
}
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(35, 1, 0.001, 100);
camera.up.set(0, 0, 1);
const controls = new OrbitControls(camera, canvas);
controls.enableDamping = false;
scene.add(new THREE.HemisphereLight(0xffffff, 0x60646c, 1.6));
const headlight = new THREE.DirectionalLight(0xffffff, 1.9);
headlight.position.set(0.4, 0.6, 1);
camera.add(headlight);
const keyLight = new THREE.DirectionalLight(0xffffff, 0.6);
keyLight.position.set(1, -1, 2);
scene.add(camera, keyLight);

const groups = {
  object: new THREE.Group(),
  fingers: new THREE.Group(),
  markers: new THREE.Group(),
  table: new THREE.Group(),
  hand: new THREE.Group(),
  forces: new THREE.Group(),
};
for (const g of Object.values(groups)) scene.add(g);
let objectMesh = null;
let frame = { center: new THREE.Vector3(), diag: 0.1 };
let renderQueued = false;
let labelTimer = null;

function requestRender() {
  if (renderQueued) return;
  renderQueued = true;
  requestAnimationFrame(() => {
    renderQueued = false;
    renderer.render(scene, camera);
    placeLabels();
    clearTimeout(labelTimer);
    labelTimer = setTimeout(occludeLabels, 120);
  });
}
controls.addEventListener("change", requestRender);

function resize() {
  const stage = $("#stage");
  const w = stage.clientWidth, h = stage.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  requestRender();
}
new ResizeObserver(resize).observe($("#stage"));

function srgbToLinear(rgb) {
  const c = new THREE.Color().setRGB(rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, THREE.SRGBColorSpace);
  return [c.r, c.g, c.b];
}

function material(rgb, opacity = 1, extra = {}) {
  const c = new THREE.Color().setRGB(rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, THREE.SRGBColorSpace);
  return new THREE.MeshStandardMaterial({
    color: c, roughness: 0.55, metalness: 0.0, transparent: opacity < 1, opacity,
    depthWrite: opacity >= 1, ...extra,
  });
}

function clearGroup(g) {
  for (const child of [...g.children]) {
    g.remove(child);
    child.traverse((o) => {
      if (o.geometry) o.geometry.dispose();
      if (o.material) o.material.dispose();
    });
  }
}

function buildObject(geo) {
  clearGroup(groups.object);
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(geo.vertices), 3));
  g.setIndex(new THREE.BufferAttribute(geo.faces, 1));
  g.setAttribute("color", new THREE.BufferAttribute(new Float32Array(geo.vertices.length), 3));
  g.computeVertexNormals();
  g.computeBoundingBox();
  objectMesh = new THREE.Mesh(
    g,
    new THREE.MeshStandardMaterial({ vertexColors: true, roughness: 0.62, metalness: 0.0, side: THREE.DoubleSide }),
  );
  groups.object.add(objectMesh);
  const box = g.boundingBox;
  frame = { center: box.getCenter(new THREE.Vector3()), diag: box.getSize(new THREE.Vector3()).length() };
  paint(null);
  frameCamera();
}

function frameCamera() {
  const { center, diag } = frame;
  const dir = new THREE.Vector3(0.45, -1.0, 0.8).normalize();
  camera.position.copy(center).addScaledVector(dir, diag * 2.0);
  camera.near = diag / 200;
  camera.far = diag * 200;
  camera.updateProjectionMatrix();
  controls.target.copy(center);
  controls.update();
  requestRender();
}

// The colour of each vertex: the legend entry of its status (quality interpolates the
// two-colour entry), or NEUTRAL without a plan.
function paint(heatmap) {
  if (!objectMesh) return;
  const n = state.geometry.count;
  const srgb = new Uint8Array(3 * n);
  if (!heatmap) {
    for (let i = 0; i < n; i++) srgb.set(NEUTRAL, 3 * i);
  } else {
    const byStatus = new Map(heatmap.legend.map((e) => [e.status, e.colours]));
    for (let i = 0; i < n; i++) {
      const colours = byStatus.get(heatmap.status[i]) || [NEUTRAL];
      let rgb = colours[0];
      if (colours.length === 2) {
        const q = heatmap.quality[i], a = colours[0], b = colours[1];
        rgb = [0, 1, 2].map((k) => Math.round(a[k] + q * (b[k] - a[k])));
      }
      srgb.set(rgb, 3 * i);
    }
  }
  state.vertexColours = srgb;
  const attr = objectMesh.geometry.getAttribute("color");
  const lut = new Map();
  for (let i = 0; i < n; i++) {
    const key = (srgb[3 * i] << 16) | (srgb[3 * i + 1] << 8) | srgb[3 * i + 2];
    let lin = lut.get(key);
    if (!lin) {
      lin = srgbToLinear([srgb[3 * i], srgb[3 * i + 1], srgb[3 * i + 2]]);
      lut.set(key, lin);
    }
    attr.setXYZ(i, lin[0], lin[1], lin[2]);
  }
  attr.needsUpdate = true;
  requestRender();
}

// A finger: fingertip sphere centred at p + r n and a link capsule of radius r, length L along
// n (planner/geometry/collision.py). Without a finger model: a small marker sphere at p.
function fingerMesh(position, normal, finger, rgb, opacity) {
  const p = new THREE.Vector3(...position);
  const n = new THREE.Vector3(...normal).normalize();
  if (!finger) {
    const s = new THREE.Mesh(new THREE.SphereGeometry(frame.diag * 0.012, 24, 16), material(rgb));
    s.position.copy(p);
    return s;
  }
  const r = finger.radius, L = finger.length;
  const group = new THREE.Group();
  const c0 = p.clone().addScaledVector(n, r);
  const capsule = new THREE.Mesh(new THREE.CapsuleGeometry(r, L, 8, 24), material(rgb, opacity));
  capsule.position.copy(c0).addScaledVector(n, L / 2);
  capsule.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), n);
  group.add(capsule);
  const tip = new THREE.Mesh(new THREE.SphereGeometry(r * 0.22, 12, 8), material(rgb));
  tip.position.copy(p);
  group.add(tip);
  return group;
}

function drawScene() {
  clearGroup(groups.fingers);
  clearGroup(groups.markers);
  clearGroup(groups.table);
  const req = state.plan ? state.request : state.synth ? state.synth.request : requestBody(false);
  const f = req && req.finger ? req.finger : null;
  const withHand = state.plan ? Boolean(state.request.hand) : state.hand.on;
  const finger = !withHand && f && typeof f.radius === "number" && f.radius > 0 && typeof f.length === "number" && f.length >= 0 ? f : null;
  const contacts = state.plan
    ? state.plan.fixed_contacts.map((c) => ({ position: c.position, shown: c.normal }))
    : withHand || state.synth ? [] : state.contacts;
  for (const c of contacts) {
    groups.fingers.add(fingerMesh(c.position, c.shown || [0, 0, 1], finger, FIXED_RGB, 0.55));
  }
  if (state.plan) {
    const dot = new THREE.SphereGeometry(frame.diag * 0.0085, 20, 14);
    const mat = material(GRASP_RGB, 1, { emissive: new THREE.Color(0x40002f) });
    state.plan.grasps.forEach((g, i) => {
      const m = new THREE.Mesh(dot, i === selectedGrasp() ? material([30, 30, 30]) : mat);
      m.position.set(...g.position).addScaledVector(new THREE.Vector3(...g.normal), frame.diag * 0.004);
      groups.markers.add(m);
    });
    const gi = selectedGrasp();
    if (gi !== null && !withHand) {
      const g = state.plan.grasps[gi];
      groups.fingers.add(fingerMesh(g.position, g.normal, finger, GRASP_RGB, 0.6));
    }
  }
  const sg = selectedSynth();
  if (sg) { // the selected whole grasp's contacts, where its fingertips touch
    const dot = new THREE.SphereGeometry(frame.diag * 0.0085, 20, 14);
    const mat = material(GRASP_RGB, 1, { emissive: new THREE.Color(0x40002f) });
    for (const c of sg.contacts) {
      const m = new THREE.Mesh(dot, mat);
      m.position.set(...c.position).addScaledVector(new THREE.Vector3(...c.normal), frame.diag * 0.004);
      groups.markers.add(m);
    }
  }
  if (state.selected && state.selected.kind === "vertex") {
    const v = vertex(state.selected.index);
    const ring = new THREE.Mesh(
      new THREE.SphereGeometry(frame.diag * 0.009, 20, 14),
      material([20, 20, 20], 1, { emissive: new THREE.Color(0x111111) }),
    );
    ring.position.set(...v);
    groups.markers.add(ring);
  }
  const table = req && req.obstacles && req.obstacles.length ? req.obstacles[0] : null;
  if (table && table.type === "plane" && typeof table.point[2] === "number") {
    const size = frame.diag * 2.2;
    const plane = new THREE.Mesh(
      new THREE.PlaneGeometry(size, size),
      material([150, 128, 98], 0.45, { side: THREE.DoubleSide, roughness: 0.9 }),
    );
    plane.position.set(frame.center.x, frame.center.y, table.point[2]);
    groups.table.add(plane);
    const grid = new THREE.GridHelper(size, 22, 0x6b5a44, 0x8c7a62);
    grid.rotation.x = Math.PI / 2;
    grid.position.set(frame.center.x, frame.center.y, table.point[2] + frame.diag * 0.0005);
    grid.material.transparent = true;
    grid.material.opacity = 0.35;
    groups.table.add(grid);
  }
  buildLabels();
  drawForces();
  refreshForces();
  requestRender();
  return poseHand();
}

function selectedGrasp() {
  return state.selected && state.selected.kind === "grasp" ? state.selected.index : null;
}

// The selected grasp of a synthesis (its document's), or null.
function selectedSynth() {
  if (!state.synth || !state.selected || state.selected.kind !== "synth") return null;
  return state.synth.doc.grasps[state.selected.index] || null;
}

function vertex(i) {
  const v = state.geometry.vertices;
  return [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
}

// Rank labels over the view, dimmed where the object hides the grasp.
let labels = [];
function buildLabels() {
  const root = $("#labels");
  root.replaceChildren();
  labels = [];
  if (!state.plan) return;
  state.plan.grasps.slice(0, MAX_LABELS).forEach((g, i) => {
    const el = document.createElement("div");
    el.className = "label" + (i === selectedGrasp() ? " selected" : "");
    el.textContent = String(g.rank);
    root.appendChild(el);
    labels.push({ el, position: new THREE.Vector3(...g.position), normal: new THREE.Vector3(...g.normal) });
  });
}

function toScreen(point) {
  camera.updateMatrixWorld(); // current even before the next frame is drawn
  const rect = canvas.getBoundingClientRect();
  const v = new THREE.Vector3(...point).project(camera);
  return { x: (v.x + 1) / 2 * rect.width, y: (1 - v.y) / 2 * rect.height, inFront: v.z < 1 };
}

function placeLabels() {
  for (const l of labels) {
    const s = toScreen(l.position.toArray());
    l.el.style.display = s.inFront ? "" : "none";
    l.el.style.left = `${s.x}px`;
    l.el.style.top = `${s.y}px`;
  }
}

const raycaster = new THREE.Raycaster();
function occludeLabels() {
  if (!objectMesh) return;
  for (const l of labels) {
    const from = l.position.clone().addScaledVector(l.normal, frame.diag * 0.01);
    const to = camera.position.clone().sub(from);
    const dist = to.length();
    raycaster.set(from, to.normalize());
    raycaster.far = dist;
    l.el.classList.toggle("hidden-behind", raycaster.intersectObject(objectMesh, false).length > 0);
  }
  raycaster.far = Infinity;
}

// ------------------------------------------------------------------------------ the forces

// The Load panel, as typed (numbers where they parse; the service names what is wrong).
function loadValues() {
  const f = {};
  for (const name of LOAD_PARAMS) f[name] = $(`#load [name="${name}"]`).value.trim();
  return f;
}

// The load's fields of a request: {load: {mass_kg}, max_force: N or [N per contact]}, those given.
function loadFields() {
  const f = loadValues();
  const out = {};
  if (f.mass !== "") out.load = { mass_kg: num(f.mass) };
  if (f.max_force !== "") {
    out.max_force = f.max_force.includes(",") ? f.max_force.split(",").map((x) => num(x.trim())) : num(f.max_force);
  }
  return out;
}

// POST v1/forces for the selected grasp: the plan's fixed contacts (snapped) and the grasp's
// contact, the plan's friction law, the Load panel's mass under gravity -z (object frame) at
// the mesh's centre of mass. null without a mass or a selected grasp.
// The grip force and the payload are asked only when the plan's grasp does not carry them
// (a plan sent with the same load does).
function forcesRequest() {
  const gi = selectedGrasp();
  const load = loadFields();
  if (!state.plan || gi === null || !load.load) return null;
  const g = state.plan.grasps[gi];
  const held = JSON.stringify([state.request.load, state.request.max_force]) === JSON.stringify([load.load, load.max_force]);
  return {
    mesh: { id: state.meshId },
    contacts: [...state.plan.fixed_contacts, g].map((c) => ({ position: c.position, normal: c.normal })),
    ...load,
    friction: state.request.friction,
    friction_model: state.plan.friction_model,
    cone_edges: state.request.cone_edges,
    torsional_friction: state.plan.torsional_friction,
    objective: "max_normal",
    grip: !(held && "grip_force" in g),
    payload: load.max_force !== undefined && !(held && "payload" in g),
  };
}

function setForcesState(s) {
  document.body.dataset.forces = s;
}

// Solve again when the grasp, the plan or the load changed (a newer answer supersedes an older).
async function refreshForces() {
  const body = forcesRequest();
  if (!body) {
    if (state.forces) {
      state.forcesSeq++;
      state.forces = null;
      drawForces();
      renderDetails();
    }
    setForcesState("off");
    return;
  }
  const key = JSON.stringify(body);
  if (state.forces && state.forces.key === key) return;
  const seq = ++state.forcesSeq;
  const grasp = state.plan.grasps[selectedGrasp()].rank;
  state.forces = { key, body, grasp, pending: true };
  setForcesState("solving");
  drawForces();
  renderDetails();
  busy(true, "solving the contact forces…");
  try {
    const doc = await api("v1/forces", { method: "POST", headers: { "content-type": "application/json" }, body: key });
    if (seq !== state.forcesSeq) return;
    state.forces = { key, body, grasp, doc, scale: forceScale(doc) };
    setForcesState(doc.feasible ? "drawn" : "infeasible");
  } catch (exc) {
    if (seq !== state.forcesSeq) return;
    state.forces = { key, body, grasp, error: exc };
    if (exc instanceof ApiError && exc.problem.field) exc.problem = { ...exc.problem, field: `forces.${exc.problem.field}` };
    showError(exc, "Forces");
    setForcesState("error");
  } finally {
    busy(false);
    if (seq === state.forcesSeq) {
      drawForces();
      renderDetails();
    }
  }
}

// Metres of arrow per newton: the largest force's arrow is FORCE_SHARE of the object's
// bounding-box diagonal (null when every force is zero).
function forceScale(doc) {
  if (!doc.feasible) return null;
  const largest = Math.max(...doc.forces.map((f) => Math.hypot(...f)));
  return largest > 0 ? (FORCE_SHARE * frame.diag) / largest : null;
}

// One arrow: its origin at the contact, along the force the finger applies on the object,
// `length` metres (a shaft and a cone whose apex is the child named "tip"). Drawn over the
// object (the forces point into it).
function forceArrow(origin, force, length) {
  const group = new THREE.Group();
  group.position.set(...origin);
  const tip = new THREE.Object3D();
  tip.name = "tip";
  tip.position.set(0, length, 0);
  group.add(tip);
  const norm = Math.hypot(...force);
  if (!(length > 0) || !(norm > 0)) return group;
  group.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), new THREE.Vector3(...force).divideScalar(norm));
  const head = Math.min(0.35 * length, 0.04 * frame.diag);
  const radius = Math.min(0.4 * head, 0.012 * frame.diag);
  const mat = new THREE.MeshBasicMaterial({
    color: new THREE.Color().setRGB(FORCE_RGB[0] / 255, FORCE_RGB[1] / 255, FORCE_RGB[2] / 255, THREE.SRGBColorSpace),
    depthTest: false, depthWrite: false, transparent: true, opacity: 0.95,
  });
  const shaft = new THREE.Mesh(new THREE.CylinderGeometry(radius * 0.38, radius * 0.38, length - head, 12), mat);
  shaft.position.y = (length - head) / 2;
  const cone = new THREE.Mesh(new THREE.ConeGeometry(radius, head, 20), mat);
  cone.position.y = length - head / 2;
  for (const m of [shaft, cone]) {
    m.renderOrder = 10;
    group.add(m);
  }
  return group;
}

function drawForces() {
  clearGroup(groups.forces);
  const f = state.forces;
  if (f && f.doc && f.doc.feasible && f.scale) {
    const snapped = f.doc.contacts || f.body.contacts;
    f.doc.forces.forEach((force, i) => {
      groups.forces.add(forceArrow(snapped[i].position, force, Math.hypot(...force) * f.scale));
    });
  }
  groups.forces.updateMatrixWorld(true);
  renderForceLegend();
  requestRender();
}

// What the scene shows of the forces: per arrow its origin and tip (object frame, metres, read
// from the drawn objects' world matrices), for tests and the console.
function forcesDrawn() {
  return groups.forces.children.map((g) => ({
    origin: new THREE.Vector3().setFromMatrixPosition(g.matrixWorld).toArray(),
    tip: new THREE.Vector3().setFromMatrixPosition(g.getObjectByName("tip").matrixWorld).toArray(),
    meshes: g.children.filter((m) => m.isMesh).length,
  }));
}

// A force's digits, rounding noise around zero shown as 0 (never "-0.000").
const fixed = (x, digits = 3) => (Math.abs(x) < 0.5 * 10 ** -digits ? 0 : Number(x)).toFixed(digits);
const newtons = (x, digits = 3) => `${fixed(x, digits)} N`;
const limitText = (m) => (Array.isArray(m) ? `(${m.map((x) => fixed(x, 2)).join(", ")}) N` : newtons(m, 2));

// Why no forces are drawn, from the server's answer: the certificate says whether the finger
// limit is what fails (its bound multipliers) or the friction cones themselves.
function forcesMessage(f) {
  const doc = f.doc;
  const mass = `${Number(f.body.load.mass_kg).toFixed(3)} kg`;
  if (doc.status === "infeasible") {
    const z = doc.certificate ? doc.certificate.bound_multipliers : [];
    const limited = f.body.max_force !== undefined && z.some((x) => x > 0);
    const why = limited
      ? `not with at most ${limitText(f.body.max_force)} per finger`
      : f.body.friction === 0
        ? "frictionless fingers cannot balance its weight"
        : "no forces inside the friction cones balance its weight, however hard the fingers press";
    return `Grasp ${f.grasp} cannot hold ${mass}: ${why} (a checked Farkas certificate)`;
  }
  return `Grasp ${f.grasp}: the force solver failed (${doc.status}) ${doc.message || ""}`.trim();
}

// The legend's row: the arrows' scale and the largest force, or why there are none.
function renderForceLegend() {
  const root = $("#legend");
  let row = $("#forces-legend");
  const f = state.forces;
  if (!f || (!f.doc && !f.pending)) {
    if (row) row.remove();
    return;
  }
  if (!row) {
    row = document.createElement("div");
    row.id = "forces-legend";
    row.className = "entry forces";
  }
  root.appendChild(row);
  const sw = document.createElement("span");
  sw.className = "swatch arrow";
  sw.style.background = `rgb(${FORCE_RGB.join(",")})`;
  const text = document.createElement("span");
  text.className = "text";
  if (f.pending) text.textContent = `forces of grasp ${f.grasp}: solving…`;
  else if (!f.doc.feasible) {
    row.classList.add("infeasible");
    text.textContent = forcesMessage(f);
  } else {
    const largest = Math.max(...f.doc.forces.map((v) => Math.hypot(...v)));
    text.textContent = f.scale
      ? `forces of grasp ${f.grasp} · 1 N = ${(f.scale * 1e3).toPrecision(3)} mm · largest ${newtons(largest)}`
      : `forces of grasp ${f.grasp}: none needed`;
  }
  row.classList.toggle("infeasible", Boolean(f.doc && !f.doc.feasible));
  row.replaceChildren(sw, text);
}

// The grasp details' rows of the forces (the server's numbers).
function forceRows() {
  const f = state.forces;
  if (!f) return [];
  const rows = [["load", `${fmt(f.body.load.mass_kg, 3)} kg, gravity −z` +
    (f.body.max_force === undefined ? "" : `, ≤ ${limitText(f.body.max_force)} per finger`)]];
  if (f.pending) return [...rows, ["forces", "solving…"]];
  if (f.error) return [...rows, ["forces", f.error.message]];
  const doc = f.doc;
  if (!doc.feasible) return [...rows, ["forces", forcesMessage(f)]];
  const n = doc.forces.length;
  rows.push(["normal forces", doc.normal_forces.map((x) => fixed(x)).join(", ") + " N"]);
  doc.forces.forEach((v, i) => {
    rows.push([`force ${i + 1}${i === n - 1 ? " (this grasp)" : ""}`, `(${v.map((x) => fixed(x)).join(", ")}) N`]);
  });
  rows.push(["largest normal force", newtons(doc.objective)]);
  if (f.scale) rows.push(["arrows", `1 N = ${(f.scale * 1e3).toPrecision(3)} mm`]);
  if (doc.grip) {
    rows.push(["grip force", doc.grip.feasible ? `${newtons(doc.grip.force)} (every direction)` : "not every direction holds"]);
  }
  if (doc.payload) rows.push(["payload", `${fmt(doc.payload.mass_kg, 3)} kg (worst direction ${vec(doc.payload.worst_direction, 2)})`]);
  return rows;
}

// The plan's own grip force and payload of a grasp (a plan sent with a load or a finger limit).
function holdingRows(g) {
  const rows = [];
  if ("grip_force" in g) {
    rows.push(["grip force", g.grip_force === null ? "no force holds the load" : `${newtons(g.grip_force)} (every direction)`]);
  }
  if ("payload" in g) {
    rows.push(["payload", g.payload === null ? "—" : `${fmt(g.payload, 3)} kg` +
      (g.payload_direction ? ` (worst direction ${vec(g.payload_direction, 2)})` : "")]);
  }
  return rows;
}

// ------------------------------------------------------------------------------- the hand

// The hand's collision shapes as the server posed them (POST v1/hands/{id}/shapes: each
// shape's 4 x 4 row-major transform in the object frame; cylinders and capsules along their
// own z axis, three.js builds them along y). Nothing kinematic is computed here.
function shapeGeometry(s) {
  switch (s.kind) {
    case "box": {
      const h = s.half_extents;
      return new THREE.BoxGeometry(2 * h[0], 2 * h[1], 2 * h[2]);
    }
    case "sphere":
      return new THREE.SphereGeometry(s.radius, 24, 16);
    case "cylinder":
      return new THREE.CylinderGeometry(s.radius, s.radius, s.length, 24).rotateX(Math.PI / 2);
    case "capsule":
      return new THREE.CapsuleGeometry(s.radius, s.length, 6, 20).rotateX(Math.PI / 2);
    case "mesh": {
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(s.vertices.flat()), 3));
      g.setIndex(new THREE.BufferAttribute(Uint32Array.from(s.faces.flat()), 1));
      g.computeVertexNormals();
      return g;
    }
    default:
      throw new ApiError({ title: "Unknown shape", detail: `a link's shape of kind ${JSON.stringify(s.kind)}` });
  }
}

// The links of the n-th finger: those its joints carry (GET v1/hands/{id}: links with their joint).
function nthLinks(info, finger) {
  const f = info && (info.fingers || []).find((x) => x.name === finger);
  if (!f) return new Set();
  const joints = new Set(f.joints.map((j) => (typeof j === "string" ? j : j.name)));
  return new Set((info.links || []).filter((l) => joints.has(l.joint)).map((l) => l.name));
}

function buildHand(doc, finger) {
  clearGroup(groups.hand);
  const nth = nthLinks(state.hand.info, finger);
  for (const link of doc.links) {
    if (!link.shapes.length) continue;
    const g = new THREE.Group();
    g.name = link.link;
    const rgb = nth.has(link.link) ? HAND_NTH_RGB : HAND_RGB;
    for (const s of link.shapes) {
      const m = new THREE.Mesh(shapeGeometry(s), material(rgb, 0.85, { depthWrite: true }));
      m.matrixAutoUpdate = false;
      m.matrix.set(...s.transform.flat());
      m.userData.kind = s.kind;
      g.add(m);
    }
    groups.hand.add(g);
  }
  groups.hand.updateMatrixWorld(true);
  requestRender();
}

// Once per hand: the camera takes in the object and the hand, looking across the palm-object
// line (from the side, a little from above) so that neither hides the other.
function frameHand() {
  const box = new THREE.Box3().setFromObject(groups.hand);
  const handCentre = box.getCenter(new THREE.Vector3());
  box.union(objectMesh.geometry.boundingBox);
  const centre = box.getCenter(new THREE.Vector3());
  const diag = box.getSize(new THREE.Vector3()).length();
  const d = handCentre.clone().sub(frame.center).normalize();
  const up = new THREE.Vector3(0, 0, 1);
  const side = new THREE.Vector3().crossVectors(up, d);
  if (side.lengthSq() < 1e-6) side.set(1, 0, 0);
  const dir = side.normalize().addScaledVector(up, 0.7).addScaledVector(d, -0.25).normalize();
  camera.position.copy(centre).addScaledVector(dir, diag * 1.7);
  camera.near = diag / 200;
  camera.far = diag * 200;
  camera.updateProjectionMatrix();
  controls.target.copy(centre);
  controls.update();
  requestRender();
}

// The panel's hand: {id, wrist: {position, quaternion}, joints, finger}, as typed (numbers where
// they parse; the service names what is wrong).
function handValues() {
  const id = $("#hand-id").value || $("#hand-other").value.trim();
  const triple = (text) => text.split(",").map((x) => num(x.trim()));
  const joints = {};
  for (const line of $("#hand-joints").value.split(/[\n;]+/)) {
    const t = line.trim();
    if (!t) continue;
    const k = t.indexOf("=");
    if (k < 0) joints[t] = t; // no value: the service says which joint
    else joints[t.slice(0, k).trim()] = num(t.slice(k + 1).trim());
  }
  return {
    id,
    wrist: { position: triple($("#hand-position").value), quaternion: triple($("#hand-quaternion").value) },
    joints,
    finger: $("#hand-finger").value,
  };
}

function fillHand(h) {
  $("#hand-position").value = h.wrist.position.join(", ");
  $("#hand-quaternion").value = h.wrist.quaternion.join(", ");
  $("#hand-joints").value = Object.entries(h.joints).map(([k, v]) => `${k}=${v}`).join("\n");
  if (h.finger) {
    const sel = $("#hand-finger");
    if (![...sel.options].some((o) => o.value === h.finger)) sel.append(new Option(h.finger, h.finger));
    sel.value = h.finger;
  }
}

// GET v1/hands/{id}: its fingers go into the finger select (the current choice kept if it has it).
async function loadHand(id) {
  const info = await api(`v1/hands/${encodeURIComponent(id)}`);
  state.hand.info = info;
  const sel = $("#hand-finger");
  const keep = sel.value;
  sel.replaceChildren(...info.fingers.map((f) => new Option(f.name, f.name)));
  if (info.fingers.some((f) => f.name === keep)) sel.value = keep;
  return info;
}

async function demoHand() {
  const h = await api("viewer/demo-hand");
  $("#hand-id").value = h.id;
  $("#hand-other-label").hidden = true;
  await loadHand(h.id);
  fillHand(h);
  return h;
}

// Draw the hand in the selected grasp's configuration (the placed joints plus the grasp's
// `joints`; of a synthesis, the grasp's wrist and every joint), or as placed when no grasp is
// selected. Resolves true once drawn (or nothing to do).
async function poseHand() {
  state.hand.seq++; // a pose still in flight is superseded
  const planned = state.plan && state.request.hand ? state.request.hand : null;
  const sg = selectedSynth();
  if (state.synth) { // a whole grasp of the synthesis: its wrist and every joint
    if (!sg) {
      clearGroup(groups.hand);
      state.hand.posed = null;
      requestRender();
      return true;
    }
    // each whole grasp puts the hand elsewhere: the camera takes in each one
    const base = { id: state.synth.request.hand.id, wrist: sg.wrist, finger: null };
    return drawHand(base, sg.joints, sg.rank, `${base.id}#${sg.rank}`);
  }
  if (!planned && !state.hand.on) {
    clearGroup(groups.hand);
    state.hand.posed = null;
    requestRender();
    return true;
  }
  const base = planned || handValues();
  if (!base.id) return true;
  const gi = selectedGrasp();
  const g = planned && gi !== null ? state.plan.grasps[gi] : null;
  const joints = { ...base.joints, ...(g && g.joints ? g.joints : {}) };
  return drawHand(base, joints, g ? g.rank : null);
}

// The hand `base` ({id, wrist, finger}) with `joints`, posed by the service and drawn; `grasp`
// the rank it shows (null: as placed); the camera frames it once per `frameKey`.
async function drawHand(base, joints, grasp, frameKey = base.id) {
  const seq = ++state.hand.seq;
  const key = JSON.stringify([base.id, base.wrist, joints, base.finger]);
  if (state.hand.posed && state.hand.posed.key === key) return true;
  busy(true, "posing the hand…");
  try {
    if (!state.hand.info || state.hand.info.id !== base.id) await loadHand(base.id);
    const doc = await api(`v1/hands/${encodeURIComponent(base.id)}/shapes`, {
      method: "POST", headers: { "content-type": "application/json" },
      body: JSON.stringify({ wrist: base.wrist, joints }),
    });
    if (seq !== state.hand.seq) return true; // a newer pose superseded this one
    buildHand(doc, base.finger);
    if (state.hand.framed !== frameKey) {
      frameHand();
      state.hand.framed = frameKey;
    }
    state.hand.posed = { key, id: base.id, joints, finger: base.finger, grasp, doc };
    return true;
  } catch (exc) {
    if (seq !== state.hand.seq) return true;
    clearGroup(groups.hand);
    state.hand.posed = null;
    requestRender();
    // the shapes' fields (wrist, joints.X) are the hand panel's
    const field = exc instanceof ApiError && exc.problem.field;
    if (field && !field.startsWith("hand")) exc.problem = { ...exc.problem, field: `hand.${field}` };
    showError(exc, "Hand");
    return false;
  } finally {
    busy(false);
  }
}

// What the scene shows of the hand: per drawn link its shapes' kinds and centres (object frame,
// read from the drawn meshes' world matrices), for tests and the console.
function handDrawn() {
  return groups.hand.children.map((g) => ({
    link: g.name,
    shapes: g.children.map((m) => ({
      kind: m.userData.kind,
      centre: new THREE.Vector3().setFromMatrixPosition(m.matrixWorld).toArray(),
    })),
  }));
}

// The hand's box on the canvas (pixels), for tests: null when nothing is drawn.
function handScreenBox() {
  if (!groups.hand.children.length) return null;
  const box = new THREE.Box3().setFromObject(groups.hand);
  const xs = [], ys = [];
  for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y]) for (const z of [box.min.z, box.max.z]) {
    const s = toScreen([x, y, z]);
    xs.push(s.x);
    ys.push(s.y);
  }
  return { x0: Math.min(...xs), y0: Math.min(...ys), x1: Math.max(...xs), y1: Math.max(...ys) };
}

async function setHandOn(on) {
  state.hand.on = on;
  if (!on && state.hand.framed) {
    state.hand.framed = null;
    frameCamera();
  }
  $("#hand-on").checked = on;
  $("#hand-form").hidden = !on;
  $("#synth-form").hidden = !on;
  $("#synth-hint").hidden = !on;
  if (!on) state.synthMode = false;
  clearError();
  if (on && !$("#hand-position").value) {
    try {
      await demoHand();
    } catch (exc) {
      showError(exc, "Hand");
      return;
    }
  }
  handChanged();
}

function handChanged() {
  state.plan = null;
  state.synth = null;
  state.selected = null;
  paint(null);
  renderResult();
  drawScene();
  updateAddress();
  if ($("#auto").checked && (state.hand.on || state.contacts.length >= 3)) runPlan();
  else setStatus("ready");
}

// ------------------------------------------------------------------------ picking (clicks)

let downAt = null;
canvas.addEventListener("pointerdown", (e) => {
  downAt = { x: e.clientX, y: e.clientY, button: e.button };
});
canvas.addEventListener("pointerup", (e) => {
  if (!downAt || downAt.button !== 0) return;
  const moved = Math.hypot(e.clientX - downAt.x, e.clientY - downAt.y);
  downAt = null;
  if (moved > 4) return;
  const hit = pick(e.clientX, e.clientY);
  if (!hit) return;
  if (state.mode === "place") placeContact(hit);
  else inspectVertex(nearestCorner(hit));
});

// The object's surface under a point of the window (client pixels), or null.
function pick(clientX, clientY) {
  if (!objectMesh) return null;
  const rect = canvas.getBoundingClientRect();
  const ndc = new THREE.Vector2(
    ((clientX - rect.left) / rect.width) * 2 - 1,
    -((clientY - rect.top) / rect.height) * 2 + 1,
  );
  camera.updateMatrixWorld();
  raycaster.setFromCamera(ndc, camera);
  return raycaster.intersectObject(objectMesh, false)[0] || null;
}

function nearestCorner(hit) {
  let best = hit.face.a, bestD = Infinity;
  for (const i of [hit.face.a, hit.face.b, hit.face.c]) {
    const d = new THREE.Vector3(...vertex(i)).distanceToSquared(hit.point);
    if (d < bestD) { best = i; bestD = d; }
  }
  return best;
}

function placeContact(hit) {
  const p = hit.point;
  state.contacts.push({
    position: [p.x, p.y, p.z].map((x) => Number(x.toFixed(6))),
    normal: null,
    shown: hit.face.normal.toArray(),
  });
  contactsChanged();
}

function contactsChanged() {
  state.plan = null;
  state.selected = null;
  clearError();
  paint(null);
  renderContacts();
  renderResult();
  drawScene();
  updateAddress();
  if ($("#auto").checked && state.contacts.length >= 3) runPlan();
  else setStatus("ready");
}

// -------------------------------------------------------------------------- the side panel

const fmt = (x, digits = 4) => (x === null || x === undefined ? "—" : Number(x).toFixed(digits));
const mm = (x, digits = 2) => (x === null || x === undefined ? "—" : `${(x * 1e3).toFixed(digits)} mm`);
const vec = (v, digits = 4) => `(${v.map((x) => Number(x).toFixed(digits)).join(", ")})`;

function renderContacts() {
  const ol = $("#contacts");
  ol.replaceChildren();
  $("#contact-count").textContent = state.contacts.length ? `(${state.contacts.length})` : "";
  if (!state.contacts.length) {
    const li = document.createElement("li");
    li.className = "empty";
    li.textContent = "none yet: click on the object (at least 3)";
    ol.appendChild(li);
  }
  state.contacts.forEach((c, i) => {
    const li = document.createElement("li");
    const dot = document.createElement("span");
    dot.className = "dot";
    const xyz = document.createElement("span");
    xyz.className = "xyz";
    xyz.textContent = `${i}: ${c.position.map((x) => (x * 1e3).toFixed(1)).join(", ")} mm` + (c.normal ? " n" : "");
    xyz.title = `position (m) ${c.position.join(", ")}` + (c.normal ? `; normal ${c.normal.join(", ")}` : "");
    const rm = document.createElement("button");
    rm.type = "button";
    rm.textContent = "×";
    rm.title = "remove";
    rm.addEventListener("click", () => {
      state.contacts.splice(i, 1);
      contactsChanged();
    });
    li.append(dot, xyz, rm);
    ol.appendChild(li);
  });
}

function renderMeshInfo() {
  const s = state.summary;
  $("#empty").hidden = Boolean(s);
  if (!s) {
    clearGroup(groups.object);
    clearGroup(groups.fingers);
    clearGroup(groups.markers);
    clearGroup(groups.table);
    clearGroup(groups.forces);
    objectMesh = null;
    buildLabels();
    requestRender();
    $("#mesh-info").textContent = "no mesh";
    return;
  }
  const ext = s.extents.map((x) => (x * 1e3).toFixed(1)).join(" × ");
  $("#mesh-info").textContent =
    `${s.id === "demo" ? "demo (torus)" : s.id.slice(0, 12)} · ${s.vertices} vertices, ${s.faces} faces · ` +
    `${ext} mm${s.watertight ? "" : " · not watertight"}`;
  $("#mesh-info").title = [s.id, ...s.warnings].join("\n");
  $("#mesh-id").value = s.id;
}

function renderResult() {
  if (state.synth) {
    renderSynthesis();
    return;
  }
  $("#last-column").textContent = "robust mm";
  const doc = state.plan;
  const wasHidden = $("#results").hidden;
  $("#results").hidden = !doc;
  if (wasHidden !== !doc) resize();
  $("#legend").hidden = !doc || !doc.heatmap;
  if (!doc) {
    renderDetails();
    return;
  }
  const free = doc.collision_free_count === null ? "" : `, ${doc.collision_free_count} collision-free`;
  $("#summary").textContent =
    `${doc.fingers} fingers: ${doc.candidates_tested} candidates tested, ${doc.feasible_count} ` +
    `force closure${free} · ${fmt(doc.timings_ms.total, 0)} ms`;
  const ul = $("#warnings");
  ul.replaceChildren(...doc.warnings.map((w) => Object.assign(document.createElement("li"), { textContent: w })));
  const body = $("#grasps tbody");
  body.replaceChildren();
  doc.grasps.forEach((g, i) => {
    const tr = document.createElement("tr");
    tr.dataset.rank = String(g.rank);
    if (i === selectedGrasp()) tr.classList.add("selected");
    const cells = [g.rank, fmt(g.epsilon), fmt(g.margin), fmt(g.min_friction, 3),
      g.robustness === null ? "∞" : (g.robustness * 1e3).toFixed(1)];
    cells.forEach((text, k) => {
      const td = document.createElement("td");
      if (k === 0) td.className = "rank";
      td.textContent = String(text);
      tr.appendChild(td);
    });
    tr.addEventListener("click", () => selectGrasp(i));
    body.appendChild(tr);
  });
  if (!doc.grasps.length) {
    const tr = document.createElement("tr");
    const td = Object.assign(document.createElement("td"), { colSpan: 5, textContent: "no grasp to rank" });
    tr.appendChild(td);
    body.appendChild(tr);
  }
  renderLegend(doc.heatmap);
  renderDetails();
}

// The grasps of a synthesis with a hand: rank, epsilon, margin, min friction, hand clearance.
function renderSynthesis() {
  const doc = state.synth.doc;
  const wasHidden = $("#results").hidden;
  $("#results").hidden = false;
  if (wasHidden) resize();
  $("#legend").hidden = true;
  $("#last-column").textContent = "clear mm";
  $("#summary").textContent =
    `${doc.grasps.length} whole grasps of hand ${doc.hand} (${doc.fingers.join(", ")}) · ` +
    `${doc.strategy}, ${doc.wrist_samples} wrist samples, ended by ${doc.ended_by} · ${fmt(doc.timings_ms.total, 0)} ms`;
  const ul = $("#warnings");
  ul.replaceChildren(...doc.warnings.map((w) => Object.assign(document.createElement("li"), { textContent: w })));
  const body = $("#grasps tbody");
  body.replaceChildren();
  const si = state.selected && state.selected.kind === "synth" ? state.selected.index : null;
  doc.grasps.forEach((g, i) => {
    const tr = document.createElement("tr");
    tr.dataset.rank = String(g.rank);
    if (i === si) tr.classList.add("selected");
    const cells = [g.rank, fmt(g.epsilon), fmt(g.margin), fmt(g.min_friction, 3),
      g.clearance === null ? "∞" : (g.clearance * 1e3).toFixed(1)];
    cells.forEach((text, k) => {
      const td = document.createElement("td");
      if (k === 0) td.className = "rank";
      td.textContent = String(text);
      tr.appendChild(td);
    });
    tr.addEventListener("click", () => selectSynth(i));
    body.appendChild(tr);
  });
  if (!doc.grasps.length) {
    const tr = document.createElement("tr");
    const td = Object.assign(document.createElement("td"), { colSpan: 5, textContent: "no grasp found" });
    tr.appendChild(td);
    body.appendChild(tr);
  }
  renderDetails();
}

function selectSynth(i) {
  state.selected = { kind: "synth", index: i };
  renderResult();
  return drawScene();
}

function renderLegend(heatmap) {
  const root = $("#legend");
  root.replaceChildren();
  if (!heatmap) return;
  const order = [4, 5, 3, 2, 6, 1, 0];
  const entries = [...heatmap.legend].sort((a, b) => order.indexOf(a.status) - order.indexOf(b.status));
  for (const e of entries) {
    const row = document.createElement("div");
    row.dataset.status = String(e.status);
    const sw = document.createElement("span");
    sw.className = "swatch";
    const css = e.colours.map((c) => `rgb(${c.join(",")})`);
    sw.style.background = css.length === 2 ? `linear-gradient(90deg, ${css[0]}, ${css[1]})` : css[0];
    const count = heatmap.status.filter((s) => s === e.status).length;
    row.className = count ? "entry" : "entry zero";
    const label = document.createElement("span");
    label.textContent = `${e.label} · ${count}`;
    row.append(sw, label);
    root.appendChild(row);
  }
  renderForceLegend();
}

function renderDetails() {
  const box = $("#details");
  const dl = $("#details-list");
  dl.replaceChildren();
  const rows = [];
  const sel = state.selected;
  const sg = selectedSynth();
  if (!sel || (!state.plan && !sg)) {
    box.hidden = true;
    return;
  }
  if (sg) {
    $("#details-title").textContent = `Grasp ${sg.rank}: the whole hand`;
    rows.push(
      ["epsilon", fmt(sg.epsilon, 5)], ["margin", fmt(sg.margin, 5)],
      ["min_friction", fmt(sg.min_friction, 4)],
      ["hand clearance", sg.clearance === null ? "∞" : mm(sg.clearance)],
      ["collision free", String(sg.collision_free)],
      ["wrist position", vec(sg.wrist.position)], ["wrist quaternion", vec(sg.wrist.quaternion)],
      ["certificate", `finger ${sg.certificate.finger}, B⁻¹g < 0, max ${fmt(Math.max(...sg.certificate.coefficients), 4)}`],
      ...sg.contacts.map((c) => [`${c.finger} (${c.link})`, `${vec(c.position)} · candidate ${c.candidate}`]),
      ...Object.entries(sg.joints).map(([k, v]) => [k, `${fmt(v, 4)} rad`]),
    );
    rows.push(...holdingRows(sg));
  } else if (sel.kind === "grasp") {
    const g = state.plan.grasps[sel.index];
    $("#details-title").textContent = `Grasp ${g.rank}: finger ${state.plan.fingers} here`;
    rows.push(
      ["epsilon", fmt(g.epsilon, 5)], ["margin", fmt(g.margin, 5)],
      ["min_friction", fmt(g.min_friction, 4)], ["robustness", g.robustness === null ? "∞" : mm(g.robustness)],
      [g.joints ? "hand clearance" : "clearance", g.clearance === null ? "— (no finger model)" : mm(g.clearance)],
      ["collision free", g.collision_free === null ? "not checked" : String(g.collision_free)],
      [state.request.candidates && state.request.candidates.source === "surface" ? "sample" : "vertex", String(g.candidate)],
      ["position", vec(g.position)], ["normal", vec(g.normal, 3)],
      ["certificate", certificateText(g.certificate)],
    );
    if (g.epsilon_upper !== null && g.epsilon_upper !== undefined) {
      rows.splice(1, 0, ["epsilon upper", fmt(g.epsilon_upper, 5)]); // Coulomb: an interval
    }
    if (g.joints) {
      rows.push(["finger", state.request.hand.finger],
        ...Object.entries(g.joints).map(([k, v]) => [k, `${fmt(v, 4)} rad`]));
    }
    rows.push(...holdingRows(g));
    if (state.forces && state.forces.key && state.forces.grasp === g.rank) rows.push(...forceRows());
  } else {
    const i = sel.index;
    const h = state.plan.heatmap;
    const entry = h.legend.find((e) => e.status === h.status[i]);
    $("#details-title").textContent = `Vertex ${i}`;
    rows.push(["status", entry ? entry.label : String(h.status[i])], ["margin", fmt(h.margin[i], 5)],
      ["quality", fmt(h.quality[i], 3)]);
    const fc = state.inspect && state.inspect.vertex === i ? state.inspect : null;
    if (fc && fc.pending) rows.push(["epsilon", "…"]);
    else if (fc && fc.error) rows.push(["epsilon", fc.error]);
    else if (fc) rows.push(["force closure", String(fc.doc.force_closure)], ["epsilon", fmt(fc.doc.epsilon, 5)]);
    rows.push(["min_friction, robustness, clearance", "computed for ranked grasps"], ["position", vec(vertex(i))]);
  }
  for (const [k, v] of rows) {
    dl.append(Object.assign(document.createElement("dt"), { textContent: k }),
      Object.assign(document.createElement("dd"), { textContent: v }));
  }
  box.hidden = false;
}

// A ranked grasp's certificate in one line: a basis (linearised, B⁻¹g < 0) or, under Coulomb,
// contact forces each strictly inside its cone (the least slack of the contacts).
function certificateText(c) {
  if (!c) return "—";
  if (c.coefficients) return `B⁻¹g < 0, max ${fmt(Math.max(...c.coefficients), 4)}`;
  return `contact forces, least slack ${fmt(Math.min(...c.slack), 4)}`;
}

function selectGrasp(i) {
  state.selected = { kind: "grasp", index: i };
  renderResult();
  return drawScene();
}

async function inspectVertex(i) {
  if (!state.plan || !state.plan.heatmap) {
    showError(new ApiError({ title: "Nothing to inspect", detail: "plan first: the vertices' states come with a plan" }), "Inspect");
    return;
  }
  const h = state.plan.heatmap;
  if (h.status[i] === 5) { // the vertex of a ranked grasp: its full details
    let best = 0, bestD = Infinity;
    state.plan.grasps.forEach((g, k) => {
      const d = new THREE.Vector3(...g.position).distanceToSquared(new THREE.Vector3(...vertex(i)));
      if (d < bestD) { best = k; bestD = d; }
    });
    selectGrasp(best);
    return;
  }
  state.selected = { kind: "vertex", index: i };
  state.inspect = { vertex: i, pending: true };
  renderResult();
  drawScene();
  if (h.status[i] === 4) {
    state.inspect = { vertex: i, error: "a fixed contact" };
    renderDetails();
    return;
  }
  const body = {
    mesh: { id: state.meshId },
    contacts: [...state.plan.fixed_contacts.map((c) => ({ position: c.position, normal: c.normal })),
      { position: vertex(i) }],
    friction: state.request.friction,
    cone_edges: state.request.cone_edges,
    friction_model: state.request.friction_model, // the plan's law, as its heatmap
  };
  try {
    const doc = await api("v1/force-closure", { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) });
    if (state.inspect && state.inspect.vertex === i) state.inspect = { vertex: i, doc };
  } catch (exc) {
    if (state.inspect && state.inspect.vertex === i) state.inspect = { vertex: i, error: exc.message };
  }
  renderDetails();
}

// ------------------------------------------------------------------- requests and address

function formValues() {
  const out = {};
  for (const name of PARAMS) out[name] = $(`#params [name="${name}"]`).value.trim();
  return out;
}

function num(text) {
  const x = Number(text);
  return text !== "" && Number.isFinite(x) ? x : text; // the service names a bad value
}

function requestBody(heatmap = true) {
  if (!state.meshId) return null;
  const f = formValues();
  const body = {
    mesh: { id: state.meshId },
    contacts: state.contacts.map((c) => (c.normal ? { position: c.position, normal: c.normal } : { position: c.position })),
    friction: num(f.friction),
    cone_edges: num(f.cone_edges),
    method: f.method,
    friction_model: f.friction_model,
    rank_by: f.rank_by,
    top_k: num(f.top_k),
    candidates: f.candidates === "surface"
      ? { source: "surface", count: num(f.samples), seed: num(f.seed) }
      : { source: "vertices" },
    obstacles: [],
    return_heatmap: heatmap,
  };
  if (f.finger_radius !== "") {
    body.finger = { radius: num(f.finger_radius), length: num(f.finger_length || "0.03"), clearance: num(f.clearance || "0") };
  }
  if (f.table !== "") body.obstacles.push({ type: "plane", point: [0, 0, num(f.table)], normal: [0, 0, 1] });
  Object.assign(body, loadFields()); // each grasp then reports its grip force and payload
  if (state.hand.on) { // the placed fingertips are the fixed contacts; the hand is the finger model
    body.hand = handValues();
    delete body.contacts;
    delete body.finger;
  }
  return body;
}

function addressQuery() {
  const q = new URLSearchParams();
  if (state.meshId) q.set("mesh", state.meshId);
  for (const c of state.contacts) q.append("contact", [...c.position, ...(c.normal || [])].map(String).join(","));
  const f = formValues();
  const defaults = {
    friction: "0.5", cone_edges: "8", finger_length: "0.03", clearance: "0", top_k: "10",
    method: "exact", friction_model: "coulomb", rank_by: "epsilon", candidates: "vertices",
    samples: "2000", seed: "0",
  };
  for (const name of PARAMS) {
    if (f[name] === "" || f[name] === defaults[name]) continue;
    if ((name === "finger_length" || name === "clearance") && f.finger_radius === "") continue;
    if ((name === "samples" || name === "seed") && f.candidates !== "surface") continue;
    q.set(name, f[name]);
  }
  const load = loadValues();
  for (const name of LOAD_PARAMS) if (load[name] !== "") q.set(name, load[name]);
  if (state.hand.on) {
    const h = handValues();
    q.delete("contact");
    q.set("hand", h.id);
    q.set("wrist", [...h.wrist.position, ...h.wrist.quaternion].map(String).join(","));
    q.set("joints", Object.entries(h.joints).map(([k, v]) => `${k}:${v}`).join(","));
    q.set("nth", h.finger);
    if (state.synthMode) { // whole grasps: the search chooses the wrist and the joints
      for (const name of ["wrist", "joints", "nth", "top_k", "method", "friction_model", "rank_by"]) q.delete(name);
      q.set("synthesize", $("#synth-count").value.trim());
    }
  }
  return q.toString().replace(/%2C/g, ",").replace(/%3A/g, ":");
}

function updateAddress() {
  const query = addressQuery();
  const url = `${location.pathname}?${query}`;
  history.replaceState(null, "", url);
  $("#permalink").href = url;
}

// `keep`: select the same grasp (candidate) again if the new plan has it (a changed load).
async function runPlan({ keep = false } = {}) {
  if (state.synthMode && state.hand.on) return runSynthesis(); // the hand panel synthesises
  const body = requestBody(true);
  if (!body) return;
  state.synth = null;
  if (!body.hand && state.contacts.length < 3) {
    showError(new ApiError({ title: "Too few fingertips", detail: `place at least 3 fixed fingertips; ${state.contacts.length} so far`, field: "contacts" }), "Plan");
    return;
  }
  const seq = ++state.requestSeq;
  clearError();
  setStatus("planning");
  busy(true, "planning…");
  updateAddress();
  try {
    const doc = await api("v1/plan", { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) });
    if (seq !== state.requestSeq) return; // a newer request superseded this one
    const before = keep && state.plan && selectedGrasp() !== null ? state.plan.grasps[selectedGrasp()].candidate : null;
    const again = doc.grasps.findIndex((g) => g.candidate === before);
    state.plan = doc;
    state.request = body;
    state.selected = doc.grasps.length ? { kind: "grasp", index: Math.max(again, 0) } : null;
    paint(doc.heatmap);
    renderResult();
    if (await drawScene()) setStatus("planned");
  } catch (exc) {
    if (seq !== state.requestSeq) return;
    state.plan = null;
    paint(null);
    renderResult();
    drawScene();
    showError(exc, "Plan");
  } finally {
    busy(false);
  }
}

// Whole grasps of the hand panel's hand (POST /v1/grasps with `hand`: the search chooses the
// wrist and every joint), with the Plan panel's friction, cone edges, candidates and table.
function synthesisBody() {
  const plan = requestBody(false);
  const body = {
    mesh: plan.mesh,
    hand: { id: handValues().id },
    count: num($("#synth-count").value.trim()),
    friction: plan.friction,
    cone_edges: plan.cone_edges,
    candidates: plan.candidates.source === "surface"
      ? { source: "surface", count: plan.candidates.count }
      : { source: "vertices" },
    seed: num(formValues().seed),
    obstacles: plan.obstacles,
  };
  Object.assign(body, loadFields());
  return body;
}

async function runSynthesis() {
  if (!state.meshId) return;
  state.synthMode = true;
  const body = synthesisBody();
  const seq = ++state.requestSeq;
  clearError();
  setStatus("synthesising");
  busy(true, "synthesising whole grasps…");
  updateAddress();
  try {
    const doc = await api("v1/grasps", { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) });
    if (seq !== state.requestSeq) return;
    state.plan = null;
    state.synth = { doc, request: body };
    state.selected = doc.grasps.length ? { kind: "synth", index: 0 } : null;
    paint(null);
    renderResult();
    if (await drawScene()) setStatus("synthesised");
  } catch (exc) {
    if (seq !== state.requestSeq) return;
    state.synth = null;
    state.selected = null;
    renderResult();
    drawScene();
    showError(exc, "Synthesis");
  } finally {
    busy(false);
  }
}

async function openMesh(id, { keepContacts = false } = {}) {
  state.requestSeq++; // a plan still in flight was for the previous mesh: drop its answer
  clearError();
  setStatus("loading");
  busy(true, "loading mesh…");
  state.plan = null;
  state.selected = null;
  if (!keepContacts) state.contacts = [];
  try {
    const [summary, geo] = await Promise.all([
      api(`v1/meshes/${encodeURIComponent(id)}`),
      api(`v1/meshes/${encodeURIComponent(id)}/geometry`),
    ]);
    state.meshId = summary.id;
    state.summary = summary;
    state.geometry = {
      vertices: Float64Array.from(geo.vertices.flat()),
      faces: Uint32Array.from(geo.faces.flat()),
      count: geo.vertices.length,
    };
    buildObject(state.geometry);
    renderMeshInfo();
    renderContacts();
    renderResult();
    drawScene();
    updateAddress();
    setStatus("ready");
    return true;
  } catch (exc) {
    state.meshId = null;
    state.summary = null;
    renderMeshInfo();
    renderContacts();
    renderResult();
    showError(exc, `Mesh ${id}`);
    return false;
  } finally {
    busy(false);
  }
}

const FORMATS = ["stl", "obj", "ply", "off", "glb"];
async function uploadFile(file) {
  const ext = (file.name.split(".").pop() || "").toLowerCase();
  const units = $("#units").value;
  const query = new URLSearchParams({ units });
  if (FORMATS.includes(ext)) query.set("format", ext);
  clearError();
  busy(true, `uploading ${file.name}…`);
  let summary;
  try {
    summary = await api(`v1/meshes?${query}`, {
      method: "POST", headers: { "content-type": "application/octet-stream" }, body: file,
    });
  } catch (exc) {
    showError(exc, `Upload of ${file.name}`);
    return;
  } finally {
    busy(false);
  }
  await openMesh(summary.id);
  if (summary.warnings.length) $("#mesh-info").title = summary.warnings.join("\n");
}

// --------------------------------------------------------------------------- wiring, start

function parseContact(text, i) {
  const parts = text.split(",").map((s) => s.trim());
  const values = parts.map(Number);
  if (!(values.length === 3 || values.length === 6) || values.some((x) => parts[0] === "" || !Number.isFinite(x))) {
    throw new ApiError({
      title: "Invalid address",
      detail: `contact[${i}]: expected X,Y,Z or X,Y,Z,NX,NY,NZ (numbers, metres); got ${JSON.stringify(text)}`,
      field: `contacts[${i}]`,
    });
  }
  return { position: values.slice(0, 3), normal: values.length === 6 ? values.slice(3) : null, shown: values.length === 6 ? values.slice(3) : null };
}

function setMode(mode) {
  state.mode = mode;
  for (const r of document.querySelectorAll('input[name="mode"]')) r.checked = r.value === mode;
  canvas.style.cursor = mode === "place" ? "crosshair" : "help";
}

function wire() {
  for (const r of document.querySelectorAll('input[name="mode"]')) {
    r.addEventListener("change", () => setMode(r.value));
  }
  $("#params").addEventListener("submit", (e) => {
    e.preventDefault();
    runPlan();
  });
  $("#params").addEventListener("change", () => {
    updateAddress();
    if ($("#auto").checked && state.contacts.length >= 3) runPlan();
    else if (!state.plan) drawScene();
  });
  $("#load").addEventListener("submit", (e) => e.preventDefault());
  $("#load").addEventListener("change", () => {
    clearError();
    updateAddress();
    // its grip forces and payloads; after a failed plan (a bad mass) there is no plan to
    // replan from, but the corrected load must plan again
    const plannable = state.plan || state.hand.on || state.contacts.length >= 3;
    if (plannable && $("#auto").checked) runPlan({ keep: true });
    else refreshForces();
  });
  $("#hand-on").addEventListener("change", () => setHandOn($("#hand-on").checked));
  $("#hand-form").addEventListener("submit", (e) => e.preventDefault());
  $("#hand-form").addEventListener("change", async (e) => {
    if (e.target.id === "hand-id" || e.target.id === "hand-other") {
      const id = $("#hand-id").value || $("#hand-other").value.trim();
      $("#hand-other-label").hidden = Boolean($("#hand-id").value);
      if (!id) return;
      try {
        await loadHand(id);
      } catch (exc) {
        showError(exc, `Hand ${id}`);
        return;
      }
    }
    handChanged();
  });
  $("#synth-form").addEventListener("submit", (e) => {
    e.preventDefault();
    runSynthesis();
  });
  $("#hand-demo").addEventListener("click", async () => {
    try {
      await demoHand();
    } catch (exc) {
      showError(exc, "Hand");
      return;
    }
    handChanged();
  });
  $("#clear").addEventListener("click", () => {
    state.contacts = [];
    contactsChanged();
  });
  $("#mesh-form").addEventListener("submit", (e) => {
    e.preventDefault();
    const id = $("#mesh-id").value.trim();
    if (id) openMesh(id);
  });
  $("#file").addEventListener("change", () => {
    const file = $("#file").files[0];
    if (file) uploadFile(file);
    $("#file").value = "";
  });
  $("#error .close").addEventListener("click", () => { $("#error").hidden = true; });
  $("#forget-token").addEventListener("click", () => keepToken(null));
  $("#access").hidden = !currentToken();
  const stage = $("#stage");
  let depth = 0;
  stage.addEventListener("dragenter", (e) => { e.preventDefault(); depth++; $("#drop").hidden = false; });
  stage.addEventListener("dragover", (e) => { e.preventDefault(); });
  stage.addEventListener("dragleave", () => { depth = Math.max(0, depth - 1); if (!depth) $("#drop").hidden = true; });
  stage.addEventListener("drop", (e) => {
    e.preventDefault();
    depth = 0;
    $("#drop").hidden = true;
    const file = e.dataTransfer && e.dataTransfer.files[0];
    if (file) uploadFile(file);
  });
}

async function start() {
  wire();
  const q = new URLSearchParams(location.search);
  for (const name of PARAMS) {
    if (q.has(name)) $(`#params [name="${name}"]`).value = q.get(name);
  }
  for (const name of LOAD_PARAMS) {
    if (q.has(name)) $(`#load [name="${name}"]`).value = q.get(name);
  }
  let contacts = [];
  let addressError = null;
  try {
    contacts = q.getAll("contact").map(parseContact);
  } catch (exc) {
    addressError = exc;
  }
  setMode(contacts.length || q.has("hand") ? "inspect" : "place");
  const ok = await openMesh(q.get("mesh") || "demo");
  if (!ok) return;
  if (q.has("hand") && !(await handFromAddress(q))) return;
  if (q.has("synthesize") && state.hand.on) {
    $("#synth-count").value = q.get("synthesize");
    state.synthMode = true;
  }
  state.contacts = contacts;
  for (const c of contacts) if (!c.shown) c.shown = nearestVertexNormal(c.position);
  renderContacts();
  drawScene();
  if (addressError) {
    showError(addressError, "Address"); // a malformed contact: shown, not planned
    return;
  }
  updateAddress();
  if (contacts.length >= 3 || state.hand.on) await runPlan();
}

// `hand=ID` (with `wrist=X,Y,Z,QW,QX,QY,QZ`, `joints=NAME:VALUE,...`, `nth=FINGER`; the demo
// hand's pose where not given) turns the hand panel on.
async function handFromAddress(q) {
  const id = q.get("hand");
  state.hand.on = true;
  $("#hand-on").checked = true;
  $("#hand-form").hidden = false;
  $("#synth-form").hidden = false;
  $("#synth-hint").hidden = false;
  try {
    if (id === "demo-hand") await demoHand();
    else {
      $("#hand-id").value = "";
      $("#hand-other-label").hidden = false;
      $("#hand-other").value = id;
      await loadHand(id);
    }
    if (q.has("wrist")) {
      const w = q.get("wrist").split(",");
      $("#hand-position").value = w.slice(0, 3).join(", ");
      $("#hand-quaternion").value = w.slice(3).join(", ");
    }
    if (q.has("joints")) $("#hand-joints").value = q.get("joints").split(",").map((t) => t.replace(":", "=")).join("\n");
    if (q.get("nth")) fillHand({ ...handValues(), finger: q.get("nth") });
  } catch (exc) {
    showError(exc, `Hand ${id}`);
    return false;
  }
  return true;
}

// The (three.js, smooth) normal of the vertex nearest a point: only for drawing a finger that
// has no normal yet; the planner snaps contacts itself.
function nearestVertexNormal(p) {
  if (!objectMesh) return [0, 0, 1];
  const v = state.geometry.vertices;
  let best = 0, bestD = Infinity;
  for (let i = 0; i < state.geometry.count; i++) {
    const d = (v[3 * i] - p[0]) ** 2 + (v[3 * i + 1] - p[1]) ** 2 + (v[3 * i + 2] - p[2]) ** 2;
    if (d < bestD) { best = i; bestD = d; }
  }
  const n = objectMesh.geometry.getAttribute("normal");
  return [n.getX(best), n.getY(best), n.getZ(best)];
}

// For tests and the console: the state, and where a point of the object is on the canvas.
window.viewer = {
  state,
  toScreen, // object point (m) -> canvas pixels {x, y, inFront}
  pickAt(x, y) { // canvas pixels -> {point, vertex} a click there would place or inspect
    const rect = canvas.getBoundingClientRect();
    const hit = pick(rect.left + x, rect.top + y);
    return hit ? { point: hit.point.toArray(), vertex: nearestCorner(hit) } : null;
  },
  runPlan,
  runSynthesis,
  openMesh,
  selectGrasp,
  selectSynth,
  handDrawn,
  handScreenBox,
  forcesDrawn, // the drawn force arrows: [{origin, tip, meshes}], metres
  refreshForces,
  inspectVertex,
  forgetToken: () => keepToken(null),
  THREE_REVISION: THREE.REVISION,
};
start();
