// End-to-end: the demo page in headless Debian Chromium (Playwright-core), CPU and WebGPU
// (SwiftShader) modes. The page must load without console errors, play ≥ 300 model frames
// with moving bones, and show a lower-body error with XR-MBT below the 3-point-only error on
// a clip with leg motion (the walk).
// Needs `scripts/demo.sh --build-only` first (the package, the clips, three.js).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, mkdirSync } from 'node:fs';
import { resolve } from 'node:path';
import { browserPath, withPage } from './browser.mjs';

const root = resolve(import.meta.dirname, '../..');
const artifacts = resolve(root, 'out/e2e');
const ready = existsSync(browserPath) && existsSync(resolve(root, 'web/assets/sequences/index.json'));
let walk = null;

/** The demo page, failing on any HTTP error or request that leaves the local server. */
function withDemo(extraFlags, query, body) {
  return withPage(query, ['--disable-gpu', ...extraFlags], body, {
    viewport: { width: 1280, height: 800 },
    before: (page, problems, port) => {
      page.on('response', (r) => { if (r.status() >= 400) problems.push(`HTTP ${r.status()}: ${r.url()}`); });
      page.on('request', (r) => { if (!r.url().startsWith(`http://127.0.0.1:${port}/`)) problems.push(`network request: ${r.url()}`); });
    },
  });
}

for (const [mode, extra] of [['cpu', []], ['webgpu', ['--enable-unsafe-webgpu']]]) {
  test(`demo page plays the simulator (${mode})`, { skip: !ready && 'needs /usr/bin/chromium and scripts/demo.sh --build-only', timeout: 600_000 }, async () => {
    await withDemo(extra, `?clip=kick&backend=${mode === 'cpu' ? 'cpu' : 'auto'}`, async (page, problems) => {
      await page.waitForFunction(() => (window.__xrmbtDemo?.steps ?? 0) >= 20, null, { timeout: 300_000 });
      const early = await page.evaluate(() => ({ frame: window.__xrmbtDemo.frame, bones: window.__xrmbtDemo.bones }));
      // Each loop of the clip restarts the session and replays the same poses, so the check
      // compares two different frames of the clip, read in the same poll.
      const later = await page.waitForFunction((f) => {
        const d = window.__xrmbtDemo;
        return d.steps >= 300 && d.frame !== f ? d : null;
      }, early.frame, { timeout: 600_000, polling: 1000 });
      const state = await later.jsonValue();
      mkdirSync(artifacts, { recursive: true });
      await page.screenshot({ path: resolve(artifacts, `demo-${mode}.png`) });
      assert.deepEqual(problems, []);
      const moved = state.bones.some((q, j) => q.some((v, k) => Math.abs(v - early.bones[j][k]) > 1e-3));
      assert.ok(moved, 'the avatar bones move');
      assert.equal(state.avatar, 'mesh', 'the avatars are the Anny mesh (web/assets/avatar.glb)');
      if (mode === 'cpu') {
        // The controls a visitor reaches for first: another clip, the skeleton view, the layout.
        const at = state.steps;
        await page.selectOption('#clip', 'walk');
        // ≥ 300 model frames of the walk (four loops of its 76 frames): the error check's clip.
        await page.waitForFunction((n) => window.__xrmbtDemo.clip === 'humanoid3d_walk' && window.__xrmbtDemo.steps > n + 300, at, { timeout: 300_000, polling: 500 });
        walk = (await page.evaluate(() => window.__xrmbtDemo)).mpjpe;
        console.log(`walk: lower-body MPJPE 3-point ${(100 * walk.threePoint[1]).toFixed(1)} cm, XR-MBT ${(100 * walk.xrmbt[1]).toFixed(1)} cm`);
        // The mirror twin's control: all networks by default, then off and the depth networks.
        const twin = await page.evaluate(() => window.__xrmbtDemo);
        assert.equal(twin.mirrorTwin, 'all');
        assert.ok(twin.twinMs > 0, `the default twin takes time: ${twin.twinMs} ms`);
        for (const runs of ['off', 'depth']) {
          const before = await page.evaluate(() => window.__xrmbtDemo.steps);
          await page.selectOption('#mirror-twin', runs);
          // A frame's twin time is a difference of the page's clock, which the browser coarsens
          // (to 0.1 ms): a cheap frame can read 0. So 'depth' waits for a frame that shows its
          // twin's time; one that never runs it times out here.
          const after = await (await page.waitForFunction(({ n, runs }) => {
            const d = window.__xrmbtDemo;
            return d.steps > n + 10 && (runs === 'off' || d.twinMs > 0) ? d : null;
          }, { n: before, runs }, { timeout: 120_000, polling: 500 })).jsonValue();
          assert.equal(after.mirrorTwin, runs);
          assert.ok(runs === 'off' ? after.twinMs === 0 : after.twinMs > 0, `${runs}: twin ${after.twinMs} ms`);
        }
        await page.uncheck('#show-mesh');
        await page.uncheck('#side-by-side');
        await page.waitForFunction(() => window.__xrmbtDemo.avatar === 'capsules', null, { timeout: 60_000 });
        const walked = await page.evaluate(() => window.__xrmbtDemo.steps);
        await page.waitForFunction((n) => window.__xrmbtDemo.steps > n + 30, walked, { timeout: 120_000 });
        await page.screenshot({ path: resolve(artifacts, 'demo-cpu-walk-skeleton.png') });
        assert.deepEqual(problems, [], 'no console error after switching clip, avatar and layout');
      }
      console.log(`${mode}: backend ${state.backend}, lower-body MPJPE 3-point ${(100 * state.mpjpe.threePoint[1]).toFixed(1)} cm, XR-MBT ${(100 * state.mpjpe.xrmbt[1]).toFixed(1)} cm`);
    });
  });
}

// The method's point on a clip with leg motion (the page averages every frame played, ≥ 300
// model frames of the walk here). The kick's figures are logged above: with the shipped
// weights XR-MBT is ahead there too, but only by about a centimetre.
test('XR-MBT lower-body error is below 3-point only on the walk', { skip: !ready && 'needs /usr/bin/chromium and scripts/demo.sh --build-only' }, () => {
  assert.ok(walk, 'the CPU run played the walk');
  const [, lower3] = walk.threePoint;
  const [, lowerX] = walk.xrmbt;
  assert.ok(lowerX < lower3, `XR-MBT lower body ${(100 * lowerX).toFixed(1)} cm ≥ 3-point ${(100 * lower3).toFixed(1)} cm`);
});
