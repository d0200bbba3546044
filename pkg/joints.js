// The canonical skeleton's joint table: one copy for the package's modules and the demo. The
// wasm module holds the same table (crates/xrmbt-core); index.js checks that the two agree
// when it loads the module.

/** The canonical joints, in the order of every per-joint array of a `Body`. */
export const JOINT_NAMES = Object.freeze([
  'pelvis', 'l_hip', 'r_hip', 'spine1', 'l_knee', 'r_knee', 'spine2',
  'l_ankle', 'r_ankle', 'spine3', 'l_foot', 'r_foot', 'neck', 'l_collar',
  'r_collar', 'head', 'l_shoulder', 'r_shoulder', 'l_elbow', 'r_elbow',
  'l_wrist', 'r_wrist',
]);

/** Parent index of each joint (−1 for the pelvis); a parent comes before its children. */
export const JOINT_PARENTS = Object.freeze([
  -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
]);

export const JOINT_COUNT = JOINT_NAMES.length;

/** Joint name → index into the per-joint arrays. */
export const JOINT_INDEX = Object.freeze(Object.fromEntries(JOINT_NAMES.map((name, i) => [name, i])));

/** The SPC classes of `body.labels`: the joints, then this one for the background. */
export const BACKGROUND_LABEL = JOINT_COUNT;
