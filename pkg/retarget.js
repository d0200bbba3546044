// Retargeting a Body onto three.js rigs. The body's rotations are local rotations of the
// canonical skeleton, whose rest pose is a T-pose facing −Z with every joint frame aligned
// with the world axes. A rig's bone then gets the world rotation
//     W_bone = G_joint · F⁻¹ · B_bone
// where G is the joint's world rotation (the chain of body.rotations), B the bone's rest
// (bind) world rotation and F the rotation that turns the canonical rest into the rig's rest
// (a half turn about Y for rigs facing +Z, the glTF/VRM 1.0/Mixamo convention). Bones the map
// does not name keep their rest rotation relative to their parent. No three.js import: the
// helpers use the rig's own Quaternion/Vector3 instances.

const PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19];
/** Rest height of the canonical pelvis (metres), to scale the root to the rig. */
const CANONICAL_PELVIS_HEIGHT = 0.97;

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
const JOINT_INDEX = {
  pelvis: 0, l_hip: 1, r_hip: 2, spine1: 3, l_knee: 4, r_knee: 5, spine2: 6,
  l_ankle: 7, r_ankle: 8, spine3: 9, l_foot: 10, r_foot: 11, neck: 12,
  l_collar: 13, r_collar: 14, head: 15, l_shoulder: 16, r_shoulder: 17,
  l_elbow: 18, r_elbow: 19, l_wrist: 20, r_wrist: 21,
};

// Plain quaternion maths on [x, y, z, w] arrays (no allocation of three.js objects per frame).
function mul(a, b, out = [0, 0, 0, 1]) {
  const [ax, ay, az, aw] = a;
  const [bx, by, bz, bw] = b;
  out[0] = aw * bx + ax * bw + ay * bz - az * by;
  out[1] = aw * by - ax * bz + ay * bw + az * bx;
  out[2] = aw * bz + ax * by - ay * bx + az * bw;
  out[3] = aw * bw - ax * bx - ay * by - az * bz;
  return out;
}
const inv = (q) => [-q[0], -q[1], -q[2], q[3]];

/** World rotations of the 22 canonical joints from body.rotations. */
function jointWorld(rotations) {
  const world = [];
  for (let j = 0; j < 22; j++) {
    const local = [rotations[4 * j], rotations[4 * j + 1], rotations[4 * j + 2], rotations[4 * j + 3]];
    world.push(PARENTS[j] < 0 ? local : mul(world[PARENTS[j]], local));
  }
  return world;
}

function facingRotation(facing) {
  if (facing === '+z') return [0, 1, 0, 0]; // half turn about Y
  if (facing === '-z') return [0, 0, 0, 1];
  throw new Error(`xr-mbt: options.facing is '${facing}', expected '+z' or '-z'`);
}

function checkBody(body) {
  if (!body || !(body.rotations?.length === 88) || !(body.root?.length === 3)) {
    throw new Error('xr-mbt: body must be a Body from tracker.track() (rotations: 88 values, root: 3)');
  }
}

/** Rest data of a rig, captured once per rig (its first call must see the bind pose). */
const rigs = new WeakMap();

function worldQuat(node) {
  if (!node) return [0, 0, 0, 1];
  const q = node.getWorldQuaternion(node.quaternion.clone());
  return [q.x, q.y, q.z, q.w];
}

// The body is posed in the space of the hips' parent (the rig's container), so a rig can be
// placed and turned in the scene like any object.
function captureRig(bones, nodeOf, facing) {
  const hips = nodeOf('pelvis');
  const container = hips?.parent ?? null;
  const toContainer = inv(worldQuat(container));
  const rest = new Map();
  for (const bone of bones) {
    rest.set(bone, {
      world: mul(toContainer, worldQuat(bone)),
      local: [bone.quaternion.x, bone.quaternion.y, bone.quaternion.z, bone.quaternion.w],
    });
  }
  let hipsHeight = CANONICAL_PELVIS_HEIGHT;
  if (hips) {
    const y = hips.getWorldPosition(hips.position.clone()).y;
    const floor = container ? container.getWorldPosition(hips.position.clone()).y : 0;
    if (y - floor > 0.1) hipsHeight = y - floor;
  }
  return { rest, container, F: facingRotation(facing), hipsHeight };
}

function apply(body, nodeOf, bones, key, options) {
  checkBody(body);
  const { facing = '+z', moveRoot = true } = options;
  let rig = rigs.get(key);
  if (!rig) {
    rig = captureRig(bones, nodeOf, facing);
    rigs.set(key, rig);
  }
  const C = worldQuat(rig.container);
  const G = jointWorld(body.rotations);
  const Finv = inv(rig.F);
  const world = new Map();
  const worldOf = (bone) => {
    if (world.has(bone)) return world.get(bone);
    const r = rig.rest.get(bone);
    let w;
    const joint = bone.userData.__xrmbtJoint;
    if (joint !== undefined) {
      w = mul(C, mul(mul(G[joint], Finv), r.world));
    } else if (r && bone.parent && rig.rest.has(bone.parent)) {
      w = mul(worldOf(bone.parent), r.local);
    } else {
      w = r ? mul(C, r.world) : [0, 0, 0, 1];
    }
    world.set(bone, w);
    return w;
  };
  for (const bone of bones) {
    const w = worldOf(bone);
    let parentWorld;
    if (bone.parent && rig.rest.has(bone.parent)) {
      parentWorld = worldOf(bone.parent);
    } else if (bone.parent) {
      const q = bone.parent.getWorldQuaternion(bone.quaternion.clone());
      parentWorld = [q.x, q.y, q.z, q.w];
    } else {
      parentWorld = [0, 0, 0, 1];
    }
    const local = mul(inv(parentWorld), w);
    bone.quaternion.set(local[0], local[1], local[2], local[3]);
  }
  const hips = nodeOf('pelvis');
  if (moveRoot && hips) {
    // Scale the tracked root to the rig's leg length so its feet stay on the floor.
    // body.root, in metres, relative to the container's origin and turned with it; the
    // container's scale (e.g. a 0.01 FBX armature) is undone by worldToLocal.
    const s = rig.hipsHeight / CANONICAL_PELVIS_HEIGHT;
    const target = hips.position.clone().set(body.root[0], body.root[1] * s, body.root[2]);
    if (rig.container) {
      const q = hips.quaternion.clone().set(C[0], C[1], C[2], C[3]);
      target.applyQuaternion(q).add(rig.container.getWorldPosition(hips.position.clone()));
      rig.container.worldToLocal(target);
    }
    hips.position.copy(target);
  }
}

function tagJoints(nodeOf) {
  for (const joint of JOINTS) {
    const node = nodeOf(joint);
    if (node) node.userData.__xrmbtJoint = JOINT_INDEX[joint];
  }
}

/**
 * Pose a three.js Skeleton (e.g. a SkinnedMesh's `.skeleton`) with a Body. `boneMap` maps
 * canonical joint names to bone names (default: Mixamo; a `mixamorig:` prefix is matched too).
 * Call it the first time while the rig is in its bind pose.
 * Options: `facing` ('+z' default, the rig's forward at rest), `moveRoot` (true: put the hips
 * at body.root, scaled to the rig's hip height).
 */
export function applyToSkeleton(skeleton, body, boneMap = MIXAMO_BONE_MAP, options = {}) {
  if (!skeleton?.bones?.length) throw new Error('xr-mbt: applyToSkeleton needs a THREE.Skeleton');
  const byName = new Map(skeleton.bones.map((b) => [b.name.replace(/^mixamorig\d*:?/, ''), b]));
  const nodeOf = (joint) => {
    const name = boneMap[joint];
    return name ? byName.get(name.replace(/^mixamorig\d*:?/, '')) ?? null : null;
  };
  if (!rigs.has(skeleton)) tagJoints(nodeOf);
  apply(body, nodeOf, skeleton.bones, skeleton, options);
}

/**
 * Pose a three-vrm VRM with a Body through its normalised humanoid bones (then call
 * `vrm.update(dt)`). VRM 1.0 faces +Z (for VRM 0.x call `VRMUtils.rotateVRM0(vrm)` first).
 */
export function applyToVRM(vrm, body, options = {}) {
  const humanoid = vrm?.humanoid;
  if (!humanoid?.getNormalizedBoneNode) throw new Error('xr-mbt: applyToVRM needs a three-vrm VRM');
  const nodeOf = (joint) => humanoid.getNormalizedBoneNode(VRM_BONE_MAP[joint]) ?? null;
  const bones = JOINTS.map(nodeOf).filter(Boolean);
  if (!rigs.has(vrm)) tagJoints(nodeOf);
  apply(body, nodeOf, bones, vrm, options);
}
