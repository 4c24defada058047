// The IMoS viewer: fetches /v1/motions.glb and plays it with three.js (vendored, see viewer.html).
// With "stream" ticked (?stream=1) it POSTs /v1/motions/stream and plays the skeleton and the object
// frame by frame as the lines arrive (the grasp frame at once), then loads the finished glb.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const api = (path) => new URL(path, location.href);  // relative to the page, so a proxy prefix works

// ---- status for scripts and tests -------------------------------------------------------------
const status = { ok: false, state: 'starting', revision: THREE.REVISION };
function report(patch) {
  Object.assign(status, patch);
  $('status').textContent = JSON.stringify(status);
  document.title = status.error ? `ERROR ${status.error}`
    : status.ok ? `READY clips=${(status.clips || []).length} skinned=${status.skinnedMeshes}` : `IMoS viewer (${status.state})`;
}
function message(text) { $('message').textContent = text || ''; }
window.addEventListener('error', (e) => report({ ok: false, error: String(e.message) }));
window.addEventListener('unhandledrejection', (e) => report({ ok: false, error: String(e.reason && e.reason.message || e.reason) }));

// ---- the scene ----------------------------------------------------------------------------------
const stage = $('stage');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
stage.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x202020);
scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 1.5));
const sun = new THREE.DirectionalLight(0xffffff, 2.0);
sun.position.set(1.5, 3, 4);
scene.add(sun);
const grid = new THREE.GridHelper(6, 24, 0x555555, 0x333333);
scene.add(grid);
const camera = new THREE.PerspectiveCamera(40, 1, 0.05, 100);
camera.position.set(1.2, 1.3, 3.4);
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.set(0, 0.9, 0);
controls.update();

function resize() {
  stage.style.top = `${$('controls').offsetHeight}px`;  // the canvas starts below the control bar
  const w = stage.clientWidth || window.innerWidth, h = stage.clientHeight || window.innerHeight;
  renderer.setSize(w, h);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// ---- the motion ---------------------------------------------------------------------------------
const loader = new GLTFLoader();
let model = null, mixer = null, actions = {}, current = null, playing = true, downloadUrl = null;

function selectClip(name) {
  if (!mixer || !actions[name]) return;
  const t = current ? current.time : 0;
  mixer.stopAllAction();
  current = actions[name];
  current.setLoop(THREE.LoopRepeat, Infinity);
  current.play();
  current.paused = !playing;
  current.time = Math.min(t, current.getClip().duration);
  mixer.update(0);
  $('clip').value = name;
}

function setPlaying(on) {
  playing = on;
  if (current) current.paused = !on;
  $('play').textContent = on ? 'Pause' : 'Play';
  report({ state: on ? 'playing' : 'paused' });
}

function seek(t) {
  if (!current) return;
  current.time = Math.max(0, Math.min(t, current.getClip().duration));
  mixer.update(0);
}

function frameCamera() {
  model.updateMatrixWorld(true);
  const box = new THREE.Box3().setFromObject(model, true);  // precise: the skinned vertices
  const centre = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3());
  const fit = Math.max(size.y, size.x / camera.aspect, 0.5);
  const dist = 1.25 * fit / (2 * Math.tan(THREE.MathUtils.degToRad(camera.fov / 2)));
  // The character faces +Z: look at it from the front, a little to its left.
  camera.position.set(centre.x + 0.3 * dist, centre.y + 0.1 * size.y, centre.z + size.z / 2 + 0.95 * dist);
  controls.target.copy(centre);
  controls.update();
  return box;
}

function query() {
  return new URLSearchParams({
    intent: $('intent').value, object: $('object').value,
    seed: String(Math.max(0, parseInt($('seed').value || '0', 10) || 0)),
    num_samples: String(Math.min(16, Math.max(1, parseInt($('samples').value || '1', 10) || 1))),
  });
}

async function generate() {
  const q = query();
  $('generate').disabled = true;
  message('generating\u2026');
  report({ ok: false, state: 'loading', error: undefined, request: Object.fromEntries(q), stream: undefined });
  try {
    if ($('stream').checked) {
      const end = await streamMotion(q);
      await loadGlb(api('.' + end.links.glb.replace(/^.*\/v1\//, '/v1/')), q);
    } else {
      await loadGlb(api('./v1/motions.glb?' + q), q);
    }
  } catch (e) {
    message(String(e.message || e));
    report({ ok: false, state: 'error', error: String(e.message || e) });
  } finally {
    $('generate').disabled = false;
  }
}

// ---- streaming: the skeleton and the object, frame by frame as they arrive ----------------------
let live = null;  // { bones, group, object, frames, fps, t, done }

function skeletonOf(head) {
  const sk = head.skeleton;
  const bones = sk.joints.map((name, j) => {
    const b = new THREE.Bone();
    b.name = name;
    b.position.fromArray(sk.bind_translations[j]);
    b.quaternion.fromArray(sk.bind_rotations[j]);
    return b;
  });
  const group = new THREE.Group();
  sk.parents.forEach((p, j) => (p >= 0 ? bones[p] : group).add(bones[j]));
  const helper = new THREE.SkeletonHelper(group);
  helper.material.linewidth = 2;
  group.add(helper);
  return { bones, group };
}

function showFrame(frame) {
  const s = frame.samples[0];
  live.bones.forEach((b, j) => b.quaternion.fromArray(s.rotations[j]));
  live.bones[0].position.fromArray(s.root_translation);
  if (live.object) {
    live.object.position.fromArray(s.object.translation);
    live.object.quaternion.fromArray(s.object.rotation);
  }
  live.shown = frame.frame;
}

async function onHeader(head) {
  if (model) scene.remove(model);
  if (live) scene.remove(live.group);
  mixer = null; current = null;
  live = { ...skeletonOf(head), object: null, frames: [], fps: head.fps, t: 0, done: false, shown: -1 };
  scene.add(live.group);
  loader.loadAsync(api('.' + head.object.mesh.replace(/^.*\/v1\//, '/v1/')).href).then((g) => {  // a string: three's loaders take no URL
    if (!live) return;
    live.object = g.scene;
    scene.add(live.object);
    if (live.shown >= 0) showFrame(live.frames[live.shown]);
  });
}

async function streamMotion(q) {
  const started = performance.now();
  const body = { intent: q.get('intent'), object: q.get('object'), seed: Number(q.get('seed')),
                 num_samples: Number(q.get('num_samples')) };
  const res = await fetch(api('./v1/motions/stream'), { method: 'POST', headers: { 'content-type': 'application/json' },
                                                         body: JSON.stringify(body) });
  if (!res.ok) {
    const err = await res.json().catch(() => ({ message: res.statusText }));
    throw new Error(`${res.status}: ${err.message}`);
  }
  // readsAfterFirstFrame: reads that brought frames after the first was drawn (the page did not wait)
  const state = { frames: 0, firstFrameMs: null, readsAfterFirstFrame: 0 };
  const reader = res.body.getReader(), decoder = new TextDecoder();
  let buffer = '', end = null;
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buffer += decoder.decode(value, { stream: true });
    const before = state.frames;
    let i;
    while ((i = buffer.indexOf('\n')) >= 0) {
      const m = JSON.parse(buffer.slice(0, i));
      buffer = buffer.slice(i + 1);
      if (m.type === 'header') { await onHeader(m); state.numFrames = m.num_frames; state.id = m.id; }
      else if (m.type === 'frame') {
        live.frames.push(m);
        state.frames += 1;
        if (state.frames === 1) {  // played at once: the grasp frame before the rest exists
          state.firstFrameMs = Math.round(performance.now() - started);
          showFrame(m);
        }
      } else if (m.type === 'end') { end = m; live.done = true; }
      else if (m.type === 'error') throw new Error(`${m.status}: ${m.message}`);
    }
    if (before > 0 && state.frames > before) state.readsAfterFirstFrame += 1;
    report({ state: 'streaming', stream: { ...state } });
  }
  if (!end) throw new Error('the stream ended without its closing line');
  report({ stream: { ...state, done: true, endId: end.id, shownAtEnd: live.shown } });
  return end;
}

async function loadGlb(url, q) {
  const started = performance.now();
  const res = await fetch(url);
  if (!res.ok) {
    const err = await res.json().catch(() => ({ message: res.statusText }));
    throw new Error(`${res.status}: ${err.message}`);
  }
  const buffer = await res.arrayBuffer();
  const gltf = await loader.parseAsync(buffer, '');
  if (model) scene.remove(model);
  if (live) { scene.remove(live.group); if (live.object) scene.remove(live.object); live = null; }
  model = gltf.scene;
  scene.add(model);
  let skinned = 0, bones = 0, meshes = 0;
  model.traverse((o) => {
    if (o.isSkinnedMesh) { skinned += 1; bones = o.skeleton.bones.length; o.frustumCulled = false; }
    if (o.isMesh) meshes += 1;
  });
  mixer = new THREE.AnimationMixer(model);
  actions = Object.fromEntries(gltf.animations.map((c) => [c.name, mixer.clipAction(c)]));
  $('clip').replaceChildren(...gltf.animations.map((c, i) => new Option(`${i + 1}`, c.name)));
  current = null;
  selectClip(gltf.animations[0].name);
  seek(0);
  const box = frameCamera();
  if (downloadUrl) URL.revokeObjectURL(downloadUrl);
  downloadUrl = URL.createObjectURL(new Blob([buffer], { type: 'model/gltf-binary' }));
  $('download').href = downloadUrl;
  $('download').download = `${q.get('intent')}-${q.get('object')}-${q.get('seed')}.glb`;
  message('');
  report({
    ok: true, error: undefined, motionId: res.headers.get('X-Motion-Id'), seed: Number(res.headers.get('X-Motion-Seed')),
    fetchMs: Math.round(performance.now() - started), bytes: buffer.byteLength,
    clips: gltf.animations.map((c) => ({ name: c.name, duration: c.duration, tracks: c.tracks.length })),
    skinnedMeshes: skinned, bones, meshes, box: { min: box.min.toArray(), max: box.max.toArray() },
  });
  setPlaying(playing);
}

// ---- the controls -------------------------------------------------------------------------------
let vocabulary = null;
const uploads = [];  // uploaded objects: { id, name, intents } (POST /v1/objects)
function fillObjects(preferred) {
  const intent = vocabulary.intents.find((i) => i.name === $('intent').value);
  const names = intent ? intent.objects : vocabulary.objects.map((o) => o.name);
  const mine = uploads.filter((u) => !intent || u.intents.includes(intent.name));
  $('object').replaceChildren(...mine.map((u) => new Option(`${u.name} (upload)`, u.id)),
    ...names.map((n) => new Option(n, n)));
  const values = mine.map((u) => u.id).concat(names);
  $('object').value = values.includes(preferred) ? preferred : values[0];
}

function addUpload(doc) {
  if (!uploads.some((u) => u.id === doc.id)) uploads.unshift({ id: doc.id, name: doc.name, intents: doc.intents });
  if (!doc.intents.includes($('intent').value)) {  // the object's natural intent, else its first
    const natural = doc.intents.find((i) => !['lift', 'pass', 'inspect', 'offhand'].includes(i));
    $('intent').value = natural || doc.intents[0];
  }
  fillObjects(doc.id);
  report({ upload: { id: doc.id, name: doc.name, kind: doc.kind, intents: doc.intents } });
}

async function uploadFile(file) {
  message(`uploading ${file.name}\u2026`);
  const name = file.name.replace(/\.[^.]*$/, '').replace(/[^A-Za-z0-9._ -]/g, '_').slice(0, 64) || 'object';
  const q = new URLSearchParams({ filename: file.name.replace(/[^A-Za-z0-9._ -]/g, '_').slice(-100), name });
  const res = await fetch(api('./v1/objects?' + q), { method: 'POST', body: file,
    headers: { 'Content-Type': 'application/octet-stream' } });
  const doc = await res.json();
  if (!res.ok) throw new Error(`upload: ${res.status} ${doc.message || ''}`);
  addUpload(doc);
  message(`${doc.name}: ${doc.kind}, ${doc.grasp.replace('_', ' ')}, like ${doc.condition.nearest[0].object}`);
  return doc;
}

$('upload').addEventListener('change', () => {
  const file = $('upload').files[0];
  if (file) uploadFile(file).then(() => generate()).catch((e) => {
    message(String(e.message || e));
    report({ ok: false, state: 'error', error: String(e.message || e) });
  });
});
$('intent').addEventListener('change', () => fillObjects($('object').value));
$('generate').addEventListener('click', () => generate());
$('reseed').addEventListener('click', () => { $('seed').value = String(Math.floor(Math.random() * 2147483647)); generate(); });
$('play').addEventListener('click', () => setPlaying(!playing));
$('clip').addEventListener('change', () => selectClip($('clip').value));
$('scrub').addEventListener('input', () => { if (current) seek(parseFloat($('scrub').value) * current.getClip().duration); });
window.addEventListener('keydown', (e) => {
  if (e.code === 'Space' && e.target === document.body) { e.preventDefault(); setPlaying(!playing); }
});

let last = performance.now();
function tick(now) {
  const dt = Math.min((now - last) / 1000, 0.1);
  last = now;
  if (mixer && current && playing) mixer.update(dt);
  if (live && playing && live.frames.length) {  // the stream: at its fps, never past the last frame in
    live.t += dt;
    const k = Math.min(Math.floor(live.t * live.fps), live.frames.length - 1);
    if (k !== live.shown) showFrame(live.frames[k]);
  }
  if (current) {
    const d = current.getClip().duration || 1;
    const t = current.time % d;
    if (document.activeElement !== $('scrub')) $('scrub').value = String(t / d);
    $('time').textContent = `${t.toFixed(2)} s`;
  }
  controls.update();
  renderer.render(scene, camera);
  requestAnimationFrame(tick);
}

async function main() {
  const res = await fetch(api('./v1/vocabulary'));
  if (!res.ok) throw new Error(`vocabulary: ${res.status}`);
  vocabulary = await res.json();
  $('intent').replaceChildren(...vocabulary.intents.map((i) => new Option(i.name, i.name)));
  $('intent').value = params.get('intent') || 'drink';
  const wanted = params.get('object') || 'mug';
  if (/^obj_[0-9a-f]{24}$/.test(wanted)) {  // an uploaded object: its name and intents
    const up = await fetch(api('./v1/objects/' + wanted));
    if (!up.ok) throw new Error(`object ${wanted}: ${up.status}`);
    const doc = await up.json();
    const keep = params.get('intent');
    addUpload(doc);
    if (keep) { $('intent').value = keep; fillObjects(wanted); }
  } else {
    fillObjects(wanted);
  }
  $('seed').value = params.get('seed') || '0';
  $('samples').value = params.get('num_samples') || params.get('samples') || '1';
  if (params.get('paused') === '1') playing = false;
  $('stream').checked = params.get('stream') === '1';
  requestAnimationFrame(tick);
  await generate();
  if (params.has('t')) seek(parseFloat(params.get('t')) || 0);
  if (current) report({ time: current.time, clip: current.getClip().name });
}
main().catch((e) => report({ ok: false, state: 'error', error: String(e && e.message || e) }));
