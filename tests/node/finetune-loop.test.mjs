// The developer's fine-tuning loop (README, "On a Quest 3": record, fine-tune, ship) end to end
// on a short simulated recording: `xrmbt data record` (the recorder's format) →
// `xrmbt train spc-mpe --unlabeled … --init pkg/models/default` → scripts/ship-weights.sh →
// `createBodyTracker({ model })` in the npm package, tracking XRMBT_SEQUENCE with the result.
// Needs target/release/xrmbt, scripts/build-pkg.sh, the Anny wheel and the motion capture
// (../shared/data/mocap or XRMBT_MOCAP_DIR; skips with a message without it).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync, symlinkSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { pathToFileURL } from 'node:url';
import { createBodyTracker } from '../../pkg/index.js';
import { loadSequence } from './sequence.mjs';

const root = resolve(import.meta.dirname, '../..');
const mocap = resolve(process.env.XRMBT_MOCAP_DIR ?? join(root, '../shared/data/mocap'));
const xrmbt = join(root, 'target/release/xrmbt');
const sequence = process.env.XRMBT_SEQUENCE;

function trackSequence(tracker, dir) {
  const { seq, frameInput } = loadSequence(dir);
  return seq.frames.map((_, t) => Array.from(tracker.track(frameInput(t)).joints));
}

test('a recording fine-tunes the shipped model and the npm package loads the result', { timeout: 600_000 }, async (t) => {
  if (!existsSync(mocap)) return t.skip(`no motion capture at ${mocap} (set XRMBT_MOCAP_DIR)`);
  if (!sequence) return t.skip('XRMBT_SEQUENCE is not set (scripts/test.sh makes one)');
  assert.ok(existsSync(xrmbt), 'target/release/xrmbt is not built (cargo build --release -p xrmbt-train)');
  const work = mkdtempSync(join(tmpdir(), 'xrmbt-loop-'));
  const run = (args) => execFileSync(xrmbt, args, { cwd: root, encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'] });
  try {
    // A training subject's walk as the mocap batch's data and one validation clip (the run
    // needs a validation split); a recording of the same walk through the Quest-like sensor.
    for (const [dir, file] of [['cmu_asfamc/03', '03.asf'], ['cmu_asfamc/03', '03_02.amc'], ['cmu_bvh_daz/08', '08_01.bvh']]) {
      mkdirSync(join(work, 'mocap', dir), { recursive: true });
      symlinkSync(join(mocap, dir, file), join(work, 'mocap', dir, file));
    }
    run(['data', 'build', join(work, 'mocap'), '--out', join(work, 'data')]);
    mkdirSync(join(work, 'recordings'));
    run(['data', 'record', join(mocap, 'cmu_asfamc/03/03_02.amc'), '--sensor', 'quest3', '--out', join(work, 'recordings/walk.xrmbtrec')]);
    const summary = JSON.parse(run(['data', 'recording', join(work, 'recordings/walk.xrmbtrec')]));
    assert.ok(summary.frames > 60, `${summary.frames} frames recorded`);

    const model = join(root, 'pkg/models/default');
    run(['train', 'spc-mpe', '--data', join(work, 'data'), '--synthesis', model, '--init', model,
      '--unlabeled', join(work, 'recordings'), '--out', join(work, 'run'), '--batch', '4', '--iters', '4',
      '--lr', '1e-3', '--eval-every', '4', '--pos-weight', '0', '--pos-distance-weight', '1', '--spc-weight', '1', '--depth-delay', '3']);
    const log = readFileSync(join(work, 'run/log.csv'), 'utf8').trim().split('\n');
    const header = log[0].split(',');
    const last = log.at(-1).split(',').map(Number);
    const unlabeled = last[header.indexOf('unlabeled_spc')];
    assert.ok(Number.isFinite(unlabeled) && unlabeled > 0, `unlabeled SPC-loss ${unlabeled}`);
    execFileSync(join(root, 'scripts/ship-weights.sh'), [model, join(work, 'run'), join(work, 'mine')], { cwd: root, stdio: 'ignore' });
    // The manifest counts the shipped model's steps and the four it was continued for.
    const manifest = JSON.parse(readFileSync(join(work, 'mine/model.json'), 'utf8'));
    const start = JSON.parse(readFileSync(join(model, 'model.json'), 'utf8'));
    assert.equal(manifest.trained.spc_mpe_steps, start.trained.spc_mpe_steps + 4);
    assert.equal(manifest.trained.synthesis_steps, start.trained.synthesis_steps);

    // The app's side: the fine-tuned directory as `options.model`, beside the bundled one.
    const mine = await createBodyTracker({ backend: 'cpu', model: pathToFileURL(join(work, 'mine') + '/') });
    const shipped = await createBodyTracker({ backend: 'cpu' });
    assert.ok(mine.usesDepth, 'the fine-tuned model has SPC + MPE');
    const a = trackSequence(mine, sequence);
    const b = trackSequence(shipped, sequence);
    mine.dispose();
    shipped.dispose();
    assert.ok(a.every((joints) => joints.every(Number.isFinite)), 'the fine-tuned model gave NaN');
    let moved = 0;
    for (let f = 0; f < a.length; f++) {
      for (let k = 0; k < a[f].length; k++) moved = Math.max(moved, Math.abs(a[f][k] - b[f][k]));
    }
    console.log(`fine-tuning loop: unlabeled SPC-loss ${unlabeled}; joints moved up to ${(100 * moved).toFixed(2)} cm against the shipped model`);
    // Four small steps change the pose a little: the package runs the new weights, not the
    // bundled ones, and they are not broken.
    assert.ok(moved > 1e-5, 'the fine-tuned model tracks exactly as the shipped one: not loaded');
    assert.ok(moved < 0.5, `four fine-tuning steps moved a joint ${moved} m`);
  } finally {
    rmSync(work, { recursive: true, force: true });
  }
});
