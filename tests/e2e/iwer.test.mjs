// WebXR end to end under IWER (an emulated Quest 3 in headless Chromium): trackXRFrame reads
// the viewer and controller poses and the depth itself — cpu-optimized, and gpu-optimized
// (a texture array read back by the SDK's WebGL2 pass); the wrists follow the controllers.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync } from 'node:fs';
import { resolve } from 'node:path';
import { browserPath, root, SWIFTSHADER_GL, withPage } from './browser.mjs';

const ready = existsSync(browserPath) && existsSync(resolve(root, 'tests/node_modules/iwer')) && existsSync(resolve(root, 'pkg/wasm'));

// gpu-optimized/unsigned-short: IWER's depth re-encoded as Quest Browser gives it (an R16UI
// texture array), see iwer.html.
for (const [usage, format] of (process.env.XRMBT_IWER_USAGE ?? 'cpu-optimized/float32,gpu-optimized/float32,gpu-optimized/unsigned-short').split(',').map((c) => c.split('/'))) {
  test(`trackXRFrame under IWER (${usage}, ${format})`, { skip: !ready && 'needs /usr/bin/chromium, tests/node_modules and pkg/wasm', timeout: 300_000 }, async () => {
    await withPage(`tests/e2e/iwer.html?usage=${usage}&format=${format}`, SWIFTSHADER_GL, async (page, problems) => {
      await page.waitForFunction(() => window.__iwer?.state.frames >= 60, null, { timeout: 240_000 });
      const before = await page.evaluate(() => window.__iwer.state);
      assert.equal(before.error, null);
      assert.equal(before.usage, usage);
      assert.equal(before.format, format);
      assert.ok(before.body.finite);
      assert.ok(before.depthFrames > 0, `no depth frame reached the tracker (${before.frames} frames, usage ${before.usage}, last depth ${JSON.stringify(before.lastDepth)})`);
      // Move both controllers 20 cm (left up, right sideways) and let the tracker follow.
      await page.evaluate(() => {
        const { device, state } = window.__iwer;
        device.controllers.left.position.set(-0.25, 1.3, -0.3);
        device.controllers.right.position.set(0.45, 1.1, -0.3);
        state.moveFrame = state.frames;
      });
      await page.waitForFunction(() => window.__iwer.state.frames >= window.__iwer.state.moveFrame + 30, null, { timeout: 120_000 });
      const after = await page.evaluate(() => window.__iwer.state);
      assert.deepEqual(problems, []);
      assert.equal(after.error, null);
      const wrist = (s, j) => s.body.joints.slice(3 * j, 3 * j + 3);
      const moved = (j) => wrist(after, j).map((v, k) => v - wrist(before, j)[k]);
      const miss = (d, expected) => Math.hypot(...d.map((v, k) => v - expected[k]));
      // Every frame has depth but the gpu-optimized read-back's first (it arrives a frame late).
      assert.ok(after.depthFrames >= after.frames - 1, `${after.depthFrames}/${after.frames} frames with depth (last status ${after.depthStatus})`);
      // IWER's room has no user in its depth: the body filter may keep nothing, which the
      // status says (rather than a failed read-back).
      assert.ok(['ok', 'no-body-points'].includes(after.depthStatus), after.depthStatus);
      console.log(`${usage}, ${format}: ${after.depthFrames}/${after.frames} frames with depth; left wrist moved ${moved(20).map((v) => v.toFixed(3))}, right ${moved(21).map((v) => v.toFixed(3))}`);
      assert.ok(miss(moved(20), [0, 0.2, 0]) < 0.03, `left wrist moved ${moved(20)}`);
      assert.ok(miss(moved(21), [0.2, 0, 0]) < 0.03, `right wrist moved ${moved(21)}`);
    });
  });
}
