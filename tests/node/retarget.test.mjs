// applyToSkeleton on a Mixamo-named three.js rig that faces +Z and whose bones have arbitrary
// rest frames (as exported rigs do): after posing, every bone points where the tracked body's
// bone points.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import * as THREE from 'three';
import { applyToSkeleton, createBodyTracker, JOINT_NAMES, JOINT_PARENTS, MIXAMO_BONE_MAP } from '../../pkg/index.js';

function rig(restOffsets) {
  const half = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(0, 1, 0), Math.PI);
  const world = [];
  const bones = [];
  for (let j = 0; j < 22; j++) {
    const p = JOINT_PARENTS[j];
    const offset = new THREE.Vector3(...restOffsets.slice(3 * j, 3 * j + 3)).applyQuaternion(half);
    const position = p < 0 ? new THREE.Vector3(0, 0.97, 0) : world[p].position.clone().add(offset);
    // An arbitrary rest frame per bone.
    const rotation = new THREE.Quaternion().setFromEuler(new THREE.Euler(0.3 * j, -0.2 * j, 0.1 * j + 0.5));
    world.push({ position, rotation });
    const bone = new THREE.Bone();
    bone.name = `mixamorig:${MIXAMO_BONE_MAP[JOINT_NAMES[j]]}`;
    if (p < 0) {
      bone.position.copy(position);
      bone.quaternion.copy(rotation);
    } else {
      const parentInv = world[p].rotation.clone().invert();
      bone.position.copy(position.clone().sub(world[p].position).applyQuaternion(parentInv));
      bone.quaternion.copy(parentInv.multiply(rotation));
      bones[p].add(bone);
    }
    bones.push(bone);
  }
  const armature = new THREE.Group();
  armature.add(bones[0]);
  armature.updateMatrixWorld(true);
  return { armature, skeleton: new THREE.Skeleton(bones) };
}

test('applyToSkeleton poses a +Z-facing rig with arbitrary bone frames like the body', async () => {
  // A set size: the rig is built on the skeleton the body is posed on.
  const tracker = await createBodyTracker({ backend: 'cpu', height: 1.75 });
  const { armature, skeleton } = rig(tracker.skeleton);
  applyToSkeleton(skeleton, tracker.track({ time: 0, head: { position: [0, 1.6, 0], orientation: [0, 0, 0, 1] } }));
  let body;
  for (let i = 1; i < 40; i++) {
    const s = Math.sin(i / 6) * 0.3;
    body = tracker.track({
      time: i / 60,
      head: { position: [0.2, 1.5, -0.1], orientation: [-0.2, 0.3, 0, 0.93] },
      left: { position: [-0.1, 1.2 + s, -0.45], orientation: [0, 0, 0, 1] },
      right: { position: [0.45, 0.9 - s, -0.2], orientation: [0, 0, 0, 1] },
    });
  }
  applyToSkeleton(skeleton, body);
  armature.updateMatrixWorld(true);
  const at = (j) => skeleton.bones[j].getWorldPosition(new THREE.Vector3());
  const joint = (j) => new THREE.Vector3(...body.joints.slice(3 * j, 3 * j + 3));
  let worst = 0;
  for (let j = 1; j < 22; j++) {
    const p = JOINT_PARENTS[j];
    const a = at(j).sub(at(p)).normalize();
    const b = joint(j).sub(joint(p)).normalize();
    worst = Math.max(worst, a.angleTo(b));
  }
  assert.ok(worst < 1e-3, `worst bone direction difference ${worst} rad`);
  // The hips follow the body's root.
  assert.ok(at(0).distanceTo(joint(0)) < 0.05, `hips ${at(0).toArray()} vs ${joint(0).toArray()}`);
  assert.throws(() => applyToSkeleton(skeleton, { rotations: [] }), /body must be a Body/);
});

test('posing a captured rig allocates no three.js objects and keeps no state between frames', async () => {
  const tracker = await createBodyTracker({ backend: 'cpu' });
  const bodies = [];
  for (let i = 0; i < 30; i++) {
    const s = Math.sin(i / 5) * 0.4;
    bodies.push(tracker.track({
      time: i / 60,
      head: { position: [0.1 * s, 1.6, -0.1], orientation: [0, 0.2 * s, 0, 1] },
      left: { position: [-0.3, 1.1 + s, -0.3], orientation: [0, 0, 0, 1] },
      right: { position: [0.4, 1.0 - s, -0.2], orientation: [0, 0, 0, 1] },
    }));
  }
  const posed = rig(tracker.restOffsets);
  applyToSkeleton(posed.skeleton, bodies[0]);
  // Every per-frame three.js object would come from a clone or a constructor call.
  const counted = [THREE.Quaternion.prototype, THREE.Vector3.prototype];
  const originals = counted.map((p) => p.clone);
  let clones = 0;
  counted.forEach((p, i) => { p.clone = function clone() { clones++; return originals[i].call(this); }; });
  try {
    for (const body of bodies) applyToSkeleton(posed.skeleton, body);
  } finally {
    counted.forEach((p, i) => { p.clone = originals[i]; });
  }
  assert.equal(clones, 0, `${clones} clones while posing ${bodies.length} frames`);
  // The last frame's pose equals that of a rig that saw only that frame.
  const fresh = rig(tracker.restOffsets);
  applyToSkeleton(fresh.skeleton, bodies.at(-1));
  let worst = 0;
  // Component by component: angleTo reads a quaternion a few 1e-8 off unit length (the
  // body's float32 rotations) as 5e-4 rad away from itself.
  posed.skeleton.bones.forEach((bone, j) => {
    const other = fresh.skeleton.bones[j].quaternion.toArray();
    bone.quaternion.toArray().forEach((v, i) => { worst = Math.max(worst, Math.abs(v - other[i])); });
    worst = Math.max(worst, 100 * bone.position.distanceTo(fresh.skeleton.bones[j].position));
  });
  assert.ok(worst < 1e-5, `posed after 30 frames differs from a fresh rig by ${worst}`);
  assert.throws(() => applyToSkeleton(posed.skeleton, { rotations: new Float32Array(88) }), /body must be a Body/);
});
