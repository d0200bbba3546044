// The xr-mbt demo. Simulator mode (default): plays motion clips through the real SDK — the
// headset, controller and depth-sensor streams were simulated from the clip at build time
// (`xrmbt data sequence`) and are fed to `tracker.track` frame by frame, next to a 3-point-only
// tracker and the ground truth. WebXR mode: "Enter AR" tracks the user with `trackXRFrame` and
// shows their avatar mirrored in front of them.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { createBodyTracker, JOINT_NAMES, BACKGROUND_LABEL } from 'xr-mbt';
import { Avatar, MeshAvatar, loadAvatarTemplate } from './avatar.js';
import { Recorder } from './recorder.js';

const $ = (id) => document.getElementById(id);
const LOWER = ['l_hip', 'r_hip', 'l_knee', 'r_knee', 'l_ankle', 'r_ankle', 'l_foot', 'r_foot'].map((n) => JOINT_NAMES.indexOf(n));
const HEAD = JOINT_NAMES.indexOf('head');
const params = new URLSearchParams(location.search);

// --- scene ---------------------------------------------------------------------------------
const renderer = new THREE.WebGLRenderer({ canvas: $('view'), antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(devicePixelRatio, 2));
renderer.xr.enabled = true;
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x15171c);
const camera = new THREE.PerspectiveCamera(50, 1, 0.05, 50);
// In front of the avatars (they face −Z), a little to their left.
camera.position.set(2.0, 1.7, -3.0);
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.set(0, 1, 0);
scene.add(new THREE.HemisphereLight(0xffffff, 0x334455, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(2, 4, 3);
scene.add(sun);
const grid = new THREE.GridHelper(10, 20, 0x556070, 0x2a303a);
scene.add(grid);

function resize() {
  const w = innerWidth;
  const h = innerHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
addEventListener('resize', resize);
resize();

// Point colours by SPC label: left side warm, right side cool, centre grey-white, background dim.
const labelColors = JOINT_NAMES.map((name) => new THREE.Color(name.startsWith('l_') ? 0xff8a3d : name.startsWith('r_') ? 0x3da5ff : 0xe8e8e8));
labelColors[BACKGROUND_LABEL] = new THREE.Color(0x555555);
const pointGeometry = new THREE.BufferGeometry();
pointGeometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(300), 3));
pointGeometry.setAttribute('color', new THREE.BufferAttribute(new Float32Array(300), 3));
// Drawn over everything: the points lie on the true body's surface, mostly inside the avatars.
const points = new THREE.Points(pointGeometry, new THREE.PointsMaterial({ size: 0.025, vertexColors: true, depthTest: false, transparent: true }));
points.frustumCulled = false;
points.renderOrder = 10;
scene.add(points);

const frustum = new THREE.LineSegments(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0x8fd0ff, transparent: true, opacity: 0.6 }));
frustum.geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(16 * 3), 3));
frustum.frustumCulled = false;
scene.add(frustum);

const deviceMaterial = new THREE.MeshStandardMaterial({ color: 0x222222, roughness: 0.4 });
const headset = new THREE.Mesh(new THREE.BoxGeometry(0.18, 0.1, 0.1), deviceMaterial);
const grips = [0, 1].map(() => new THREE.Mesh(new THREE.CylinderGeometry(0.02, 0.02, 0.12, 12), deviceMaterial));
scene.add(headset, ...grips);

function updatePoints(body) {
  const n = body.points.length / 3;
  const pos = pointGeometry.attributes.position.array;
  const col = pointGeometry.attributes.color.array;
  pos.set(body.points);
  for (let i = 0; i < n; i++) labelColors[body.labels[i]]?.toArray(col, 3 * i);
  pointGeometry.setDrawRange(0, n);
  pointGeometry.attributes.position.needsUpdate = true;
  pointGeometry.attributes.color.needsUpdate = true;
}

function updateFrustum(projection, transform, far = 1.6) {
  const m = new THREE.Matrix4().fromArray(transform);
  const tx = far / projection[0];
  const ty = far / projection[5];
  const o = new THREE.Vector3().applyMatrix4(m);
  const c = [[-tx, ty], [tx, ty], [tx, -ty], [-tx, -ty]].map(([x, y]) => new THREE.Vector3(x, y, -far).applyMatrix4(m));
  const segments = [o, c[0], o, c[1], o, c[2], o, c[3], c[0], c[1], c[1], c[2], c[2], c[3], c[3], c[0]];
  const a = frustum.geometry.attributes.position;
  segments.forEach((v, i) => v.toArray(a.array, 3 * i));
  a.needsUpdate = true;
}

function setDevice(mesh, pose) {
  mesh.position.fromArray(pose.position);
  mesh.quaternion.fromArray(pose.orientation);
}

// --- state -----------------------------------------------------------------------------------
// Everything the modes below share, declared before any function uses it.
let full = null; // the XR-MBT tracker
let threePoint = null; // the 3-point-only tracker beside it
// One chain of clip steps at a time (on WebGPU each step awaits the GPU).
let stepping = false;
let clip = null; // the simulator's sequence
let avatars = null; // its avatars: gt, gt3, threePoint, xrmbt
let frame = 0;
let playing = !params.has('paused');
let sums = null; // the error readout's running sums
// Side by side: the 3-point avatar (with its own ground-truth ghost) this far to the side.
const SIDE_OFFSET = 1.4;
const AVATAR_TOGGLES = { gt: 'show-gt', gt3: 'show-gt', threePoint: 'show-3pt', xrmbt: 'show-xrmbt' };
// The clip's right (the picture's left from the front) and the point the camera follows.
const clipRight = new THREE.Vector3(1, 0, 0);
const followed = new THREE.Vector3(0, 1, 0);
let xrAvatar = null; // the WebXR mode's avatar
let mirror = null; // the WebXR mode's mirror group, while a session runs
let xrSpace = null;
let shownDepthStatus = null; // the depth status the XR status line shows
const recorder = new Recorder();
// The animation loop's clock and the model frames it owes.
let last = performance.now();
let debt = 0;

// The Anny body mesh (assets/avatar.glb, built by scripts/demo.sh); the capsule rig where it
// is missing or switched off.
const { template: avatarTemplate, reason: noMeshReason } = await loadAvatarTemplate('./assets/avatar.glb');
if (!avatarTemplate) console.warn(`xr-mbt demo: capsule avatars (${noMeshReason})`);
$('show-mesh').disabled = !avatarTemplate;
$('show-mesh').checked = !!avatarTemplate;
function makeAvatar(offsets, style) {
  return avatarTemplate && $('show-mesh').checked ? new MeshAvatar(avatarTemplate, style) : new Avatar(offsets, style);
}

// --- trackers --------------------------------------------------------------------------------
async function makeTrackers(backend) {
  full?.dispose();
  threePoint?.dispose();
  // Both get the same twin: with 'all', 3-point only runs its synthesis on the mirrored user too.
  const mirrorTwin = $('mirror-twin').value;
  try {
    full = await createBodyTracker({ backend, mirrorTwin });
    threePoint = await createBodyTracker({ backend, depth: false, mirrorTwin });
    $('backend-used').textContent = `running on: ${full.backend}`;
  } catch (e) {
    $('backend-used').textContent = `${e.message} — using auto`;
    $('backend').value = 'auto';
    full = await createBodyTracker({ backend: 'auto', mirrorTwin });
    threePoint = await createBodyTracker({ backend: 'auto', depth: false, mirrorTwin });
  }
  rebuildXrAvatar();
}

// The WebXR mode's avatar; back into the mirror when a session is running.
function rebuildXrAvatar() {
  xrAvatar?.group.removeFromParent();
  xrAvatar = makeAvatar(full.restOffsets, { color: 0x4d8dff });
  if (mirror?.parent) mirror.add(xrAvatar.group);
}

// --- simulator mode --------------------------------------------------------------------------
const clips = await (await fetch('./assets/sequences/index.json')).json();
for (const c of clips) $('clip').add(new Option(`${c.name} (${c.action})`, c.name));
if (['off', 'depth', 'all'].includes(params.get('mirrorTwin'))) $('mirror-twin').value = params.get('mirrorTwin');
await makeTrackers(params.get('backend') ?? 'auto');

async function loadClip(name) {
  const entry = clips.find((c) => c.name === name) ?? clips[0];
  const seq = await (await fetch(`./assets/sequences/${entry.name}/sequence.json`)).json();
  const raw = await (await fetch(`./assets/sequences/${entry.name}/depth.u16`)).arrayBuffer();
  seq.depth = new Uint16Array(raw);
  clip = seq;
  $('clip').value = entry.name;
  faceClip(seq.frames[0]);
  buildAvatars();
  $('scrub').max = String(seq.frames.length - 1);
  seek(0);
  resetErrors();
}

function buildAvatars() {
  if (avatars) Object.values(avatars).forEach((a) => a.group.removeFromParent());
  avatars = {
    gt: makeAvatar(clip.offsets, { color: 0xffffff, opacity: 0.35 }),
    gt3: makeAvatar(clip.offsets, { color: 0xffffff, opacity: 0.35 }),
    threePoint: makeAvatar(full.restOffsets, { color: 0xff9a3d }),
    xrmbt: makeAvatar(full.restOffsets, { color: 0x4d8dff }),
  };
  Object.values(avatars).forEach((a) => scene.add(a.group));
  layoutAvatars();
}

// Visibility from the toggles, positions from the layout.
function layoutAvatars() {
  const side = $('side-by-side').checked;
  for (const [key, a] of Object.entries(avatars)) {
    a.group.visible = $(AVATAR_TOGGLES[key]).checked && (key !== 'gt3' || side);
  }
  // +X is the left of the picture from the default camera in front of the avatars.
  for (const key of ['gt3', 'threePoint']) avatars[key].group.position.copy(clipRight).multiplyScalar(side ? SIDE_OFFSET : 0);
}

// The clip's first heading: the 3-point avatar goes to the body's right (the picture's left
// from the front), and each clip starts with the camera in front of the body.
function faceClip(f) {
  const q = new THREE.Quaternion(f.rotations[0], f.rotations[1], f.rotations[2], f.rotations[3]);
  const forward = new THREE.Vector3(0, 0, -1).applyQuaternion(q).setY(0);
  if (forward.lengthSq() < 1e-6) forward.set(0, 0, -1);
  forward.normalize();
  clipRight.set(-forward.z, 0, forward.x);
  followed.set(f.joints[0], 1, f.joints[2]);
  controls.target.copy(followed).addScaledVector(clipRight, $('side-by-side').checked ? SIDE_OFFSET / 2 : 0);
  camera.position.copy(controls.target).addScaledVector(forward, 3.4).addScaledVector(clipRight, 1.2).setY(1.7);
}

// The camera follows the body over the floor (clips travel), keeping the user's orbit: it
// eases its target towards the pelvis (between the two avatars when side by side).
function follow() {
  const want = followed.clone();
  if ($('side-by-side').checked) want.addScaledVector(clipRight, SIDE_OFFSET / 2);
  const delta = want.sub(controls.target).multiplyScalar(0.15);
  delta.y = 0;
  controls.target.add(delta);
  camera.position.add(delta);
}

// Restart both trackers at frame k (a new session: the clip loops, or the user scrubbed).
function seek(k) {
  frame = k;
  full.reset();
  threePoint.reset();
}

// The error readout averages every frame played since the clip was chosen or scrubbed.
function resetErrors() {
  sums = { n: 0, threePoint: [0, 0], xrmbt: [0, 0] };
}

function errors(body, gt) {
  const e = (j) => Math.hypot(body.joints[3 * j] - gt[3 * j], body.joints[3 * j + 1] - gt[3 * j + 1], body.joints[3 * j + 2] - gt[3 * j + 2]);
  let all = 0;
  for (let j = 0; j < JOINT_NAMES.length; j++) all += e(j);
  return [all / JOINT_NAMES.length, LOWER.reduce((s, j) => s + e(j), 0) / LOWER.length];
}

async function stepClip() {
  const f = clip.frames[frame];
  const pixels = clip.width * clip.height;
  const time = f.time;
  const input = {
    time, head: f.head, left: f.left, right: f.right,
    depth: {
      data: clip.depth.subarray(frame * pixels, (frame + 1) * pixels), width: clip.width, height: clip.height,
      format: clip.depthFormat, rawValueToMeters: clip.rawValueToMeters,
      normDepthBufferFromNormView: clip.normDepthBufferFromNormView, projectionMatrix: clip.projectionMatrix, transform: f.transform,
    },
  };
  // Bodies on the CPU, promises of them on WebGPU.
  const [body, body3] = await Promise.all([full.track(input), threePoint.track({ ...input, depth: null })]);
  avatars.gt.setPose(f.rotations, f.joints.slice(0, 3), clip.offsets);
  avatars.gt3.setPose(f.rotations, f.joints.slice(0, 3), clip.offsets);
  followed.set(f.joints[0], 1, f.joints[2]);
  avatars.xrmbt.setPose(body.rotations, body.root, body.offsets);
  avatars.xrmbt.setEvidence(body.evidence);
  avatars.threePoint.setPose(body3.rotations, body3.root, body3.offsets);
  showBodySize(body.size, clip.bodyHeight);
  updatePoints(body);
  updateFrustum(clip.projectionMatrix, f.transform);
  setDevice(headset, f.head);
  setDevice(grips[0], f.left);
  setDevice(grips[1], f.right);
  const [a3, l3] = errors(body3, f.joints);
  const [ax, lx] = errors(body, f.joints);
  sums.n++;
  sums.threePoint[0] += a3; sums.threePoint[1] += l3;
  sums.xrmbt[0] += ax; sums.xrmbt[1] += lx;
  const cm = (v) => (100 * v / sums.n).toFixed(1);
  $('e-3pt-all').textContent = cm(sums.threePoint[0]);
  $('e-3pt-lower').textContent = cm(sums.threePoint[1]);
  $('e-xrmbt-all').textContent = cm(sums.xrmbt[0]);
  $('e-xrmbt-lower').textContent = cm(sums.xrmbt[1]);
  const ms = body.milliseconds;
  $('timings').textContent = `ms per frame (${full.backend})\n` +
    `depth → points ${ms.depth.toFixed(2)}\nsynthesis      ${ms.synthesis.toFixed(2)}\n` +
    (full.backend === 'webgpu'
      ? `networks (GPU) ${ms.gpu.toFixed(2)}\n`
      : `SPC            ${ms.spc.toFixed(2)}\nMPE            ${ms.mpe.toFixed(2)}\n`) +
    `mirror twin    ${ms.twin.toFixed(2)}\n` +
    `total          ${ms.total.toFixed(2)}\ndepth          ${body.depthStatus}`;
  $('frame').textContent = String(frame);
  $('scrub').value = String(frame);
  window.__xrmbtDemo = {
    frame, frames: clip.frames.length, clip: clip.clip, backend: full.backend,
    mirrorTwin: $('mirror-twin').value, twinMs: ms.twin,
    mpjpe: { threePoint: sums.threePoint.map((v) => v / sums.n), xrmbt: sums.xrmbt.map((v) => v / sums.n) },
    bones: avatars.xrmbt.bones.map((b) => b.quaternion.toArray()),
    avatar: avatars.xrmbt instanceof MeshAvatar ? 'mesh' : 'capsules',
    steps: (window.__xrmbtDemo?.steps ?? 0) + 1,
  };
  frame++;
  if (frame >= clip.frames.length) seek(0);
}

// Wait for the clip step in flight (WebGPU) before swapping trackers or clips under it.
async function idle() {
  while (stepping) await new Promise((ok) => setTimeout(ok, 5));
}
$('clip').addEventListener('change', async (e) => { await idle(); await loadClip(e.target.value); });
$('play').addEventListener('click', () => {
  playing = !playing;
  $('play').textContent = playing ? 'Pause' : 'Play';
});
$('scrub').addEventListener('input', (e) => {
  seek(Number(e.target.value));
  resetErrors();
  if (!stepping) advance(1);
});
$('backend').addEventListener('change', async (e) => {
  await idle();
  await makeTrackers(e.target.value);
  seek(frame);
  resetErrors();
});
$('mirror-twin').addEventListener('change', async (e) => {
  await idle();
  full.setMirrorTwin(e.target.value);
  threePoint.setMirrorTwin(e.target.value);
  seek(frame);
  resetErrors();
});
for (const id of ['show-gt', 'show-3pt', 'show-xrmbt', 'side-by-side']) {
  $(id).addEventListener('change', layoutAvatars);
}
$('show-mesh').addEventListener('change', async () => {
  await idle();
  buildAvatars();
  rebuildXrAvatar();
  if (!stepping) advance(1);
});
$('show-points').addEventListener('change', (e) => { points.visible = e.target.checked; });
$('show-frustum').addEventListener('change', (e) => { frustum.visible = e.target.checked; });
$('play').textContent = playing ? 'Pause' : 'Play';
await loadClip(params.get('clip') ?? clips[0].name);

// --- WebXR mode ------------------------------------------------------------------------------
async function setUpXR() {
  const status = $('xr-status');
  if (!navigator.xr) {
    status.textContent = 'WebXR is not available in this browser: simulator mode only.';
    $('enter-ar').disabled = true;
    return;
  }
  const ar = await navigator.xr.isSessionSupported('immersive-ar').catch(() => false);
  if (!ar) {
    status.textContent = 'This device has no immersive-ar sessions (open the page in Quest Browser).';
    $('enter-ar').disabled = true;
    return;
  }
  $('enter-ar').addEventListener('click', () => enterAR().catch((e) => {
    status.textContent = `could not start the AR session: ${e.message ?? e}`;
  }));
  // Enabled only now that it does something (the page starts with it disabled).
  $('enter-ar').disabled = false;
  status.textContent = 'immersive-ar is available: Enter AR tracks you with the headset.';
  async function enterAR() {
    const session = await navigator.xr.requestSession('immersive-ar', {
      requiredFeatures: ['local-floor'],
      optionalFeatures: ['depth-sensing'],
      depthSensing: { usagePreference: ['cpu-optimized', 'gpu-optimized'], dataFormatPreference: ['float32', 'luminance-alpha', 'unsigned-short'] },
    });
    renderer.xr.setReferenceSpaceType('local-floor');
    await renderer.xr.setSession(session);
    xrSpace = renderer.xr.getReferenceSpace();
    full.reset();
    status.textContent = session.depthUsage ? `depth sensing: ${session.depthUsage}, ${session.depthDataFormat}` : 'no depth sensing: 3-point synthesis only';
    scene.background = null;
    grid.visible = false;
    avatars && Object.values(avatars).forEach((a) => { a.group.visible = false; });
    headset.visible = false; // the user wears it
    // The avatar mirrored 1.2 m in front of where the user starts (a mirror plane).
    mirror = new THREE.Group();
    mirror.add(xrAvatar.group);
    scene.add(mirror);
    $('record').disabled = false;
    $('calibrate').disabled = false;
    session.addEventListener('end', () => {
      xrSpace = null;
      mirror.removeFromParent();
      scene.background = new THREE.Color(0x15171c);
      grid.visible = true;
      if (avatars) layoutAvatars();
      headset.visible = true;
      grips.forEach((g) => { g.visible = true; });
      $('record').disabled = true;
      $('calibrate').disabled = true;
    });
  }
  // Stand straight with the arms out: the next 1.5 s fix the avatar's height and arm span.
  $('calibrate').addEventListener('click', () => full.calibrate(1.5));
  $('record').addEventListener('click', () => {
    if (recorder.recording) {
      recorder.download();
      $('record').textContent = 'Record';
    } else {
      recorder.start();
      $('record').textContent = 'Stop + download';
    }
  });
}
setUpXR();

// The user's controllers, drawn at their grip poses (Quest Browser draws none in AR).
function showControllers(frameXR) {
  grips.forEach((g) => { g.visible = false; });
  for (const source of frameXR.session.inputSources) {
    const k = { left: 0, right: 1 }[source.handedness];
    const pose = k !== undefined && source.gripSpace ? frameXR.getPose(source.gripSpace, xrSpace) : null;
    if (!pose) continue;
    const { position: p, orientation: q } = pose.transform;
    setDevice(grips[k], { position: [p.x, p.y, p.z], orientation: [q.x, q.y, q.z, q.w] });
    grips[k].visible = true;
  }
}

async function xrFrame(frameXR) {
  // The poses are read now, during the XR callback; the body may come later (WebGPU).
  const captured = recorder.capture(frameXR, xrSpace);
  showControllers(frameXR);
  const body = await full.trackXRFrame(frameXR, xrSpace, { gl: renderer.getContext() });
  if (!body || !mirror) return;
  if (mirror && !mirror.userData.placed) {
    // Mirror plane 1.2 m ahead of the user's first pose, facing them.
    const head = new THREE.Vector3(...body.joints.slice(3 * HEAD, 3 * HEAD + 3));
    mirror.position.set(0, 0, 2 * (head.z - 1.2));
    mirror.scale.set(1, 1, -1);
    mirror.userData.placed = true;
  }
  if (full.depthStatus !== shownDepthStatus) {
    // Why the legs are (not) tracked from depth, in words a developer can act on.
    shownDepthStatus = full.depthStatus;
    $('xr-status').textContent = `depth: ${shownDepthStatus === 'ok' ? 'ok' : `${shownDepthStatus} — ${full.depthStatusDetail}`}`;
  }
  xrAvatar.setPose(body.rotations, body.root, body.offsets);
  xrAvatar.setEvidence(body.evidence);
  showBodySize(body.size);
  updatePoints(body);
  recorder.addCaptured(captured, body);
  const xr = window.__xrmbtXR ?? { frames: 0, depthFrames: 0 };
  window.__xrmbtXR = {
    frames: xr.frames + 1,
    depthFrames: xr.depthFrames + (body.depthSamples > 0 ? 1 : 0),
    depthStatus: body.depthStatus,
    depthUsage: frameXR.session.depthUsage ?? null,
    joints: Array.from(body.joints),
    recorded: recorder.frames,
    grips: grips.map((g) => (g.visible ? g.position.toArray() : null)),
  };
}

/** The user's size as the tracker estimates it (or was told), beside the truth if known. */
function showBodySize(size, truth) {
  const text = `height ${(100 * size.height).toFixed(0)} cm` +
    (size.confidence < 1 ? ` (estimating, ${(100 * size.confidence).toFixed(0)} %)` : '') +
    (truth ? `; the clip's body ${(100 * truth).toFixed(0)} cm` : '');
  if ($('body-size').textContent !== text) $('body-size').textContent = text;
}

// --- loop ------------------------------------------------------------------------------------
async function advance(steps) {
  stepping = true;
  try {
    for (let i = 0; i < steps; i++) await stepClip();
  } catch (e) {
    playing = false;
    $('timings').textContent = `error: ${e.message}`;
    console.error(e);
  } finally {
    stepping = false;
  }
}
renderer.setAnimationLoop((now, frameXR) => {
  if (frameXR && xrSpace) {
    xrFrame(frameXR).catch((e) => { $('xr-status').textContent = `error: ${e.message}`; });
  } else if (clip && playing) {
    debt += Math.min(now - last, 100);
    // The clips are 60 fps: one model frame per 1/60 s of wall time.
    if (!stepping && debt >= 1000 / 60) {
      const steps = Math.floor(debt / (1000 / 60));
      debt -= steps * (1000 / 60);
      advance(steps);
    }
  }
  last = now;
  if (!xrSpace) follow();
  controls.update();
  renderer.render(scene, camera);
});
