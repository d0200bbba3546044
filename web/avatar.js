// A stick-and-capsule avatar on the canonical skeleton, built from its rest offsets: one bone
// per joint (rest = identity frames, T-pose facing −Z), so body.rotations drive it directly.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import * as SkeletonUtils from 'three/addons/utils/SkeletonUtils.js';
import { JOINT_NAMES, JOINT_PARENTS } from 'xr-mbt';

const HEAD = JOINT_NAMES.indexOf('head');

/** Canonical bones (rest = identity frames) from body.rotations (22 × xyzw) and the root;
 * with `offsets` (body.offsets, the user's skeleton) the bones take its lengths, so the feet
 * land where the tracker put them. */
function poseBones(bones, rotations, root, offsets) {
  for (let j = 0; j < JOINT_NAMES.length; j++) {
    bones[j].quaternion.set(rotations[4 * j], rotations[4 * j + 1], rotations[4 * j + 2], rotations[4 * j + 3]);
    if (offsets && j > 0) bones[j].position.set(offsets[3 * j], offsets[3 * j + 1], offsets[3 * j + 2]);
  }
  bones[0].position.set(root[0], root[1], root[2]);
}

export class Avatar {
  /**
   * @param {ArrayLike<number>} offsets 22 × 3 joint offsets from the parent (metres)
   * @param {{ color: number, opacity?: number }} style
   */
  constructor(offsets, { color, opacity = 1 }) {
    this.group = new THREE.Group();
    this.bones = [];
    this.material = new THREE.MeshStandardMaterial({
      color, roughness: 0.6, transparent: opacity < 1, opacity, depthWrite: opacity >= 1, side: THREE.DoubleSide,
    });
    this.jointMaterials = [];
    const jointGeometry = new THREE.SphereGeometry(0.035, 12, 8);
    for (let j = 0; j < JOINT_NAMES.length; j++) {
      const bone = new THREE.Bone();
      const p = JOINT_PARENTS[j];
      const offset = new THREE.Vector3(offsets[3 * j], offsets[3 * j + 1], offsets[3 * j + 2]);
      if (p < 0) {
        this.group.add(bone);
      } else {
        bone.position.copy(offset);
        this.bones[p].add(bone);
        // A capsule from the parent joint to this one, in the parent's frame.
        const length = offset.length();
        if (length > 1e-3) {
          const limb = new THREE.Mesh(new THREE.CapsuleGeometry(j === HEAD ? 0.09 : 0.035, Math.max(length - 0.07, 0.01), 4, 8), this.material);
          limb.position.copy(offset).multiplyScalar(0.5);
          limb.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), offset.clone().normalize());
          this.bones[p].add(limb);
        }
      }
      const jm = this.material.clone();
      this.jointMaterials.push(jm);
      bone.add(new THREE.Mesh(jointGeometry, jm));
      this.bones.push(bone);
    }
  }

  /** Local rotations (22 × xyzw, the pelvis's in world) and the pelvis world position. */
  setPose(rotations, root, offsets) {
    poseBones(this.bones, rotations, root, offsets);
  }

  /** Colour each joint by its evidence: 0 = the avatar's colour … 1 = green (seen in depth). */
  setEvidence(evidence) {
    const seen = new THREE.Color(0x3ee37a);
    for (let j = 0; j < JOINT_NAMES.length; j++) {
      this.jointMaterials[j].color.copy(this.material.color).lerp(seen, Math.min(1, Math.max(0, evidence[j])));
    }
  }
}

/**
 * The Anny body (`assets/avatar.glb`, made by `xrmbt data avatar`): a skinned mesh whose 22
 * bones are the canonical joints at rest in the T-pose, so it takes body.rotations as they
 * are, like the capsule Avatar. Each instance has its own geometry copy for the evidence tint.
 */
export class MeshAvatar {
  /**
   * @param {THREE.Object3D} template the loaded glTF scene (see loadAvatarTemplate)
   * @param {{ color: number, opacity?: number }} style
   */
  constructor(template, { color, opacity = 1 }) {
    this.group = SkeletonUtils.clone(template);
    this.bones = JOINT_NAMES.map((name) => this.group.getObjectByName(name));
    if (this.bones.some((b) => !b?.isBone)) throw new Error('avatar.glb lacks a canonical joint bone');
    let mesh = null;
    this.group.traverse((o) => { if (o.isSkinnedMesh) mesh = o; });
    if (!mesh) throw new Error('avatar.glb has no skinned mesh');
    mesh.frustumCulled = false; // its bounds are the rest pose's; the body walks away from them
    mesh.geometry = mesh.geometry.clone();
    mesh.material = new THREE.MeshStandardMaterial({
      color: 0xffffff, vertexColors: true, roughness: 0.7, metalness: 0,
      transparent: opacity < 1, opacity, depthWrite: opacity >= 1,
    });
    this.base = new THREE.Color(color);
    // Each vertex's strongest joint: the part whose evidence tints it.
    const index = mesh.geometry.getAttribute('skinIndex');
    const weight = mesh.geometry.getAttribute('skinWeight');
    this.part = new Uint8Array(index.count);
    for (let v = 0; v < index.count; v++) {
      let best = 0;
      for (let k = 1; k < 4; k++) if (weight.getComponent(v, k) > weight.getComponent(v, best)) best = k;
      this.part[v] = index.getComponent(v, best);
    }
    this.colors = new THREE.BufferAttribute(new Float32Array(3 * index.count), 3);
    mesh.geometry.setAttribute('color', this.colors);
    this.setEvidence(new Float32Array(JOINT_NAMES.length));
  }

  setPose(rotations, root, offsets) {
    poseBones(this.bones, rotations, root, offsets);
  }

  /** Tint each body part by its joint's evidence: the avatar's colour … green (seen in depth). */
  setEvidence(evidence) {
    const seen = new THREE.Color(0x3ee37a);
    const tints = [];
    for (let j = 0; j < JOINT_NAMES.length; j++) tints.push(this.base.clone().lerp(seen, Math.min(1, Math.max(0, evidence[j]))));
    const c = this.colors.array;
    for (let v = 0; v < this.part.length; v++) {
      const t = tints[this.part[v]];
      c[3 * v] = t.r; c[3 * v + 1] = t.g; c[3 * v + 2] = t.b;
    }
    this.colors.needsUpdate = true;
  }
}

/** The avatar glTF's scene, or null (with the reason) where it cannot be loaded. */
export async function loadAvatarTemplate(url) {
  try {
    const gltf = await new GLTFLoader().loadAsync(url);
    return { template: gltf.scene, reason: null };
  } catch (e) {
    return { template: null, reason: `${url}: ${e?.message ?? e}` };
  }
}
