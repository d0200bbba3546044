// A stick-and-capsule avatar on the canonical skeleton, built from its rest offsets: one bone
// per joint (rest = identity frames, T-pose facing −Z), so body.rotations drive it directly.
import * as THREE from 'three';
import { JOINT_PARENTS } from 'xr-mbt';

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
    for (let j = 0; j < 22; j++) {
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
          const limb = new THREE.Mesh(new THREE.CapsuleGeometry(j === 15 ? 0.09 : 0.035, Math.max(length - 0.07, 0.01), 4, 8), this.material);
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
  setPose(rotations, root) {
    for (let j = 0; j < 22; j++) {
      this.bones[j].quaternion.set(rotations[4 * j], rotations[4 * j + 1], rotations[4 * j + 2], rotations[4 * j + 3]);
    }
    this.bones[0].position.set(root[0], root[1], root[2]);
  }

  /** Colour each joint by its evidence: 0 = the avatar's colour … 1 = green (seen in depth). */
  setEvidence(evidence) {
    const seen = new THREE.Color(0x3ee37a);
    for (let j = 0; j < 22; j++) {
      this.jointMaterials[j].color.copy(this.material.color).lerp(seen, Math.min(1, Math.max(0, evidence[j])));
    }
  }
}
