// The npm package as a user gets it: `npm pack` pkg/, install the tarball into a temporary
// project, track a simulated sequence through the public API only (tests/node/track-sequence.mjs).
// Needs scripts/build-pkg.sh to have run and XRMBT_SEQUENCE=DIR from `xrmbt data sequence`
// with DIR/reference.json from `xrmbt track` (the native run of the same tracker).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdtempSync, writeFileSync, copyFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';

const root = resolve(import.meta.dirname, '../..');
const sequence = process.env.XRMBT_SEQUENCE;

test('the packed tarball installs and tracks a simulated sequence', { timeout: 300_000 }, (t) => {
  if (!sequence) return t.skip('XRMBT_SEQUENCE is not set (scripts/test.sh makes one)');
  const work = mkdtempSync(join(tmpdir(), 'xrmbt-pkg-'));
  try {
    const tarball = execFileSync('npm', ['pack', '--silent', '--pack-destination', work, join(root, 'pkg')], { encoding: 'utf8' }).trim().split('\n').pop();
    writeFileSync(join(work, 'package.json'), JSON.stringify({ name: 'consumer', private: true, type: 'module' }));
    execFileSync('npm', ['install', '--silent', '--offline', '--no-audit', '--no-fund', join(work, tarball)], { cwd: work });
    copyFileSync(join(root, 'tests/node/track-sequence.mjs'), join(work, 'track.mjs'));
    copyFileSync(join(root, 'tests/node/sequence.mjs'), join(work, 'sequence.mjs'));
    const out = JSON.parse(execFileSync('node', ['track.mjs', resolve(sequence)], { cwd: work, encoding: 'utf8' }));
    console.log(JSON.stringify(out));
    for (const method of ['xrmbt', 'synthesis']) {
      const m = out[method];
      assert.equal(m.nan_frames, 0, `${method}: frames with NaN`);
      assert.ok(m.frames > 60, `${method}: ${m.frames} frames`);
      // The head joint sits under the observed headset, the wrists are pinned to the controllers.
      assert.ok(m.head_cm < 3, `${method}: head error ${m.head_cm} cm`);
      assert.ok(m.wrist_cm < 3, `${method}: wrist error ${m.wrist_cm} cm`);
      // A loose bound: it catches a broken convention (mirrored, flipped, misplaced body),
      // not accuracy, which `xrmbt eval` measures.
      assert.ok(m.mpjpe_cm < 40, `${method}: MPJPE ${m.mpjpe_cm} cm`);
    }
    assert.ok(out.xrmbt.frames_with_points > out.xrmbt.frames / 4, 'depth reached the tracker');
    // The wasm build computes what the native build computes (`xrmbt track` wrote the reference).
    const diff = out.xrmbt.max_joint_difference_vs_native_m;
    assert.ok(diff !== null && diff < 1e-3, `wasm vs native joints differ by ${diff} m`);
    assert.equal(out.synthesis.frames_with_points, 0);
  } finally {
    rmSync(work, { recursive: true, force: true });
  }
});
