// Retargeting a Body onto three.js rigs. The body's rotations are local rotations of the
// canonical skeleton, whose rest pose is a T-pose facing −Z with every joint frame aligned
// with the world axes. A rig's bone then gets the world rotation
//     W_bone = G_joint · F⁻¹ · B_bone
// where G is the joint's world rotation (the chain of body.rotations), B the bone's rest
// (bind) world rotation and F the rotation that turns the canonical rest into the rig's rest
// (a half turn about Y for rigs facing +Z, the glTF/VRM 1.0/Mixamo convention). Bones the map
// does not name keep their rest rotation relative to their parent. No three.js import: the
// helpers use the rig's own Quaternion/Vector3 instances. Everything a frame needs is made
// when a rig is first seen, so posing it allocates nothing per frame.

import { JOINT_COUNT, JOINT_INDEX, JOINT_PARENTS } from './joints.js';

/** Rest height of the canonical pelvis (metres), to scale the root to the rig. */
const CANONICAL_PELVIS_HEIGHT = 0.97;
/** The toe-ball joints' height above the floor when standing flat (skeleton.rs). */
const FOOT_CLEARANCE = 0.02;
const LEFT_LEG = ['l_hip', 'l_knee', 'l_ankle', 'l_foot'].map((name) => JOINT_INDEX[name]);

/** The standing pelvis height of the skeleton the body is posed on (`body.offsets`, the
 * user's size), or the canonical one for bodies without offsets. */
function pelvisHeight(body) {
  const o = body.offsets;
  if (!o || o.length !== 3 * JOINT_COUNT) return CANONICAL_PELVIS_HEIGHT;
  let y = 0;
  for (const j of LEFT_LEG) y += o[3 * j + 1];
  const height = FOOT_CLEARANCE - y;
  return height > 0.3 ? height : CANONICAL_PELVIS_HEIGHT;
}

/** Canonical joint → Mixamo bone name (without the `mixamorig:` prefix). */
export const MIXAMO_BONE_MAP = Object.freeze({
  pelvis: 'Hips', spine1: 'Spine', spine2: 'Spine1', spine3: 'Spine2', neck: 'Neck', head: 'Head',
  l_hip: 'LeftUpLeg', l_knee: 'LeftLeg', l_ankle: 'LeftFoot', l_foot: 'LeftToeBase',
  r_hip: 'RightUpLeg', r_knee: 'RightLeg', r_ankle: 'RightFoot', r_foot: 'RightToeBase',
  l_collar: 'LeftShoulder', l_shoulder: 'LeftArm', l_elbow: 'LeftForeArm', l_wrist: 'LeftHand',
  r_collar: 'RightShoulder', r_shoulder: 'RightArm', r_elbow: 'RightForeArm', r_wrist: 'RightHand',
});

/** Canonical joint → VRM humanoid bone name. */
export const VRM_BONE_MAP = Object.freeze({
  pelvis: 'hips', spine1: 'spine', spine2: 'chest', spine3: 'upperChest', neck: 'neck', head: 'head',
  l_hip: 'leftUpperLeg', l_knee: 'leftLowerLeg', l_ankle: 'leftFoot', l_foot: 'leftToes',
  r_hip: 'rightUpperLeg', r_knee: 'rightLowerLeg', r_ankle: 'rightFoot', r_foot: 'rightToes',
  l_collar: 'leftShoulder', l_shoulder: 'leftUpperArm', l_elbow: 'leftLowerArm', l_wrist: 'leftHand',
  r_collar: 'rightShoulder', r_shoulder: 'rightUpperArm', r_elbow: 'rightLowerArm', r_wrist: 'rightHand',
});

const JOINTS = Object.keys(MIXAMO_BONE_MAP);
const NO_OPTIONS = Object.freeze({});

// Plain quaternion maths on [x, y, z, w] arrays, into `out` (which may be `a` or `b`).
function mul(a, b, out) {
  const [ax, ay, az, aw] = a;
  const [bx, by, bz, bw] = b;
  out[0] = aw * bx + ax * bw + ay * bz - az * by;
  out[1] = aw * by - ax * bz + ay * bw + az * bx;
  out[2] = aw * bz + ax * by - ay * bx + az * bw;
  out[3] = aw * bw - ax * bx - ay * by - az * bz;
  return out;
}
function conjugate(q, out) {
  out[0] = -q[0]; out[1] = -q[1]; out[2] = -q[2]; out[3] = q[3];
  return out;
}
const identity = () => [0, 0, 0, 1];
const IDENTITY = Object.freeze(identity());

/** A node's world rotation into `out` (identity without a node), through the three.js
 * Quaternion `scratch`. */
function worldQuat(node, scratch, out) {
  if (!node) return Object.assign(out, IDENTITY);
  const q = node.getWorldQuaternion(scratch);
  out[0] = q.x; out[1] = q.y; out[2] = q.z; out[3] = q.w;
  return out;
}

/** World rotations of the canonical joints from body.rotations, into `world`. */
function jointWorld(rotations, world) {
  for (let j = 0; j < JOINT_COUNT; j++) {
    const w = world[j];
    for (let k = 0; k < 4; k++) w[k] = rotations[4 * j + k];
    if (JOINT_PARENTS[j] >= 0) mul(world[JOINT_PARENTS[j]], w, w);
  }
  return world;
}

function facingRotation(facing) {
  if (facing === '+z') return [0, 1, 0, 0]; // half turn about Y
  if (facing === '-z') return [0, 0, 0, 1];
  throw new Error(`xr-mbt: options.facing is '${facing}', expected '+z' or '-z'`);
}

function checkBody(body) {
  if (!body || !(body.rotations?.length === 4 * JOINT_COUNT) || !(body.root?.length === 3)) {
    throw new Error(`xr-mbt: body must be a Body from tracker.track() (rotations: ${4 * JOINT_COUNT} values, root: 3)`);
  }
}

/** The bones with every parent before its children. */
function parentsFirst(bones) {
  const inRig = new Set(bones);
  const placed = new Set();
  const order = [];
  const place = (bone) => {
    if (placed.has(bone)) return;
    if (inRig.has(bone.parent)) place(bone.parent);
    placed.add(bone);
    order.push(bone);
  };
  bones.forEach(place);
  return order;
}

/** Rest data and per-frame scratch of a rig, captured once per rig (its first call must see
 * the bind pose). */
const rigs = new WeakMap();

// The body is posed in the space of the hips' parent (the rig's container), so a rig can be
// placed and turned in the scene like any object.
function captureRig(bones, nodeOf, facing) {
  if (bones.length === 0) throw new Error('xr-mbt: the rig has none of the bones the map names');
  const hips = nodeOf('pelvis');
  const container = hips?.parent ?? null;
  const any = hips ?? bones[0];
  const scratch = { quaternion: any.quaternion.clone(), position: any.position.clone(), container: any.position.clone() };
  const toContainer = conjugate(worldQuat(container, scratch.quaternion, identity()), identity());
  const jointOf = new Map();
  JOINTS.forEach((name) => {
    const node = nodeOf(name);
    if (node) jointOf.set(node, JOINT_INDEX[name]);
  });
  const order = parentsFirst(bones);
  const index = new Map(order.map((bone, i) => [bone, i]));
  const records = order.map((bone) => ({
    bone,
    joint: jointOf.get(bone),
    parent: index.get(bone.parent) ?? -1,
    restWorld: mul(toContainer, worldQuat(bone, scratch.quaternion, identity()), identity()),
    restLocal: [bone.quaternion.x, bone.quaternion.y, bone.quaternion.z, bone.quaternion.w],
    world: identity(),
  }));
  let hipsHeight = CANONICAL_PELVIS_HEIGHT;
  if (hips) {
    const y = hips.getWorldPosition(scratch.position).y;
    const floor = container ? container.getWorldPosition(scratch.position).y : 0;
    if (y - floor > 0.1) hipsHeight = y - floor;
  }
  return {
    records, hips, container, hipsHeight,
    Finv: conjugate(facingRotation(facing), identity()),
    scratch,
    joints: Array.from({ length: JOINT_COUNT }, identity),
    containerWorld: identity(),
    parentWorld: identity(),
    q: identity(),
  };
}

function apply(body, rig, options) {
  const { moveRoot = true } = options;
  const C = worldQuat(rig.container, rig.scratch.quaternion, rig.containerWorld);
  const G = jointWorld(body.rotations, rig.joints);
  const q = rig.q;
  for (const r of rig.records) {
    if (r.joint !== undefined) {
      mul(C, mul(mul(G[r.joint], rig.Finv, q), r.restWorld, q), r.world);
    } else if (r.parent >= 0) {
      mul(rig.records[r.parent].world, r.restLocal, r.world);
    } else {
      mul(C, r.restWorld, r.world);
    }
    let parentWorld = IDENTITY;
    if (r.parent >= 0) parentWorld = rig.records[r.parent].world;
    else if (r.bone.parent) parentWorld = worldQuat(r.bone.parent, rig.scratch.quaternion, rig.parentWorld);
    const local = mul(conjugate(parentWorld, q), r.world, q);
    r.bone.quaternion.set(local[0], local[1], local[2], local[3]);
  }
  if (moveRoot && rig.hips) {
    // Scale the tracked root to the rig's leg length so its feet stay on the floor.
    // body.root, in metres, relative to the container's origin and turned with it; the
    // container's scale (e.g. a 0.01 FBX armature) is undone by worldToLocal.
    const s = rig.hipsHeight / pelvisHeight(body);
    const target = rig.scratch.position.set(body.root[0], body.root[1] * s, body.root[2]);
    if (rig.container) {
      const turn = rig.scratch.quaternion.set(C[0], C[1], C[2], C[3]);
      target.applyQuaternion(turn).add(rig.container.getWorldPosition(rig.scratch.container));
      rig.container.worldToLocal(target);
    }
    rig.hips.position.copy(target);
  }
}

/**
 * Pose a three.js Skeleton (e.g. a SkinnedMesh's `.skeleton`) with a Body. `boneMap` maps
 * canonical joint names to bone names (default: Mixamo; a `mixamorig:` prefix is matched too).
 * Call it the first time while the rig is in its bind pose.
 * Options: `facing` ('+z' default, the rig's forward at rest), `moveRoot` (true: put the hips
 * at body.root, scaled by the rig's hip height over the user's, `body.offsets`).
 */
export function applyToSkeleton(skeleton, body, boneMap = MIXAMO_BONE_MAP, options = NO_OPTIONS) {
  if (!skeleton?.bones?.length) throw new Error('xr-mbt: applyToSkeleton needs a THREE.Skeleton');
  checkBody(body);
  let rig = rigs.get(skeleton);
  if (!rig) {
    const byName = new Map(skeleton.bones.map((b) => [b.name.replace(/^mixamorig\d*:?/, ''), b]));
    const nodeOf = (joint) => {
      const name = boneMap[joint];
      return name ? byName.get(name.replace(/^mixamorig\d*:?/, '')) ?? null : null;
    };
    rig = captureRig(skeleton.bones, nodeOf, options.facing ?? '+z');
    rigs.set(skeleton, rig);
  }
  apply(body, rig, options);
}

/**
 * Pose a three-vrm VRM with a Body through its normalised humanoid bones (then call
 * `vrm.update(dt)`). VRM 1.0 faces +Z (for VRM 0.x call `VRMUtils.rotateVRM0(vrm)` first).
 */
export function applyToVRM(vrm, body, options = NO_OPTIONS) {
  const humanoid = vrm?.humanoid;
  if (!humanoid?.getNormalizedBoneNode) throw new Error('xr-mbt: applyToVRM needs a three-vrm VRM');
  checkBody(body);
  let rig = rigs.get(vrm);
  if (!rig) {
    const nodeOf = (joint) => humanoid.getNormalizedBoneNode(VRM_BONE_MAP[joint]) ?? null;
    rig = captureRig(JOINTS.map(nodeOf).filter(Boolean), nodeOf, options.facing ?? '+z');
    rigs.set(vrm, rig);
  }
  apply(body, rig, options);
}
