// The demo page's own WebXR mode under IWER (an emulated Quest 3 with a synthetic room for
// depth): "Enter AR" starts an immersive-ar session, the page tracks the user with
// trackXRFrame, depth frames reach the tracker, the wrists follow a 20 cm controller move
// within 3 cm, and the recorder records. Needs `scripts/demo.sh --build-only` first.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { existsSync, mkdirSync } from 'node:fs';
import { resolve } from 'node:path';
import { browserPath, SWIFTSHADER_GL, withPage } from './browser.mjs';

const root = resolve(import.meta.dirname, '../..');
const iwer = resolve(root, 'tests/node_modules/iwer/build/iwer.js');
const sem = resolve(root, 'tests/node_modules/@iwer/sem/build/iwer-sem.js');
const ready = existsSync(browserPath) && existsSync(iwer) && existsSync(resolve(root, 'web/assets/sequences/index.json'));

test('the demo page in WebXR mode under IWER', { skip: !ready && 'needs /usr/bin/chromium, tests/node_modules and scripts/demo.sh --build-only', timeout: 300_000 }, async () => {
  // The emulated headset is installed before the page's own scripts run, as the browser's
  // WebXR runtime would be.
  const installHeadset = async (page) => {
    await page.addInitScript({ path: iwer });
    await page.addInitScript({ path: sem });
    await page.addInitScript(() => {
      const device = new IWER.XRDevice(IWER.metaQuest3);
      device.installRuntime({ forceInstall: true });
      device.installSEM(IWER_SEM.SyntheticEnvironmentModule);
      device.position.set(0, 1.6, 0);
      device.controllers.left.position.set(-0.25, 1.1, -0.3);
      device.controllers.right.position.set(0.25, 1.1, -0.3);
      window.__iwerDevice = device;
      window.__iwerRoom = fetch('/tests/node_modules/@iwer/sem/captures/living_room.json')
        .then((r) => r.json()).then((room) => device.sem.loadEnvironment(room));
    });
  };
  await withPage('?clip=kick&backend=cpu&paused', SWIFTSHADER_GL, async (page, problems) => {
    await page.evaluate(() => window.__iwerRoom);
    await page.waitForFunction(() => !document.getElementById('enter-ar').disabled, null, { timeout: 120_000 });
    await page.click('#enter-ar');
    await page.waitForFunction(() => (window.__xrmbtXR?.frames ?? 0) >= 60, null, { timeout: 180_000 })
      .catch(async (e) => {
        throw new Error(`${e.message}; status '${await page.textContent('#xr-status')}', ${JSON.stringify(await page.evaluate(() => window.__xrmbtXR ?? null))}, problems ${problems.join(' | ')}`);
      });
    // The page's own control (in AR the panel sits behind the session, so no pointer click).
    await page.evaluate(() => document.getElementById('record').click());
    const before = await page.evaluate(() => window.__xrmbtXR);
    await page.evaluate(() => {
      const d = window.__iwerDevice;
      d.controllers.left.position.set(-0.25, 1.3, -0.3);
      d.controllers.right.position.set(0.45, 1.1, -0.3);
      window.__moveFrame = window.__xrmbtXR.frames;
    });
    await page.waitForFunction(() => window.__xrmbtXR.frames >= window.__moveFrame + 30, null, { timeout: 120_000 });
    const after = await page.evaluate(() => window.__xrmbtXR);
    const status = await page.textContent('#xr-status');
    assert.deepEqual(problems, []);
    const wrist = (s, j) => s.joints.slice(3 * j, 3 * j + 3);
    const moved = (j) => wrist(after, j).map((v, k) => v - wrist(before, j)[k]);
    const miss = (d, expected) => Math.hypot(...d.map((v, k) => v - expected[k]));
    console.log(`demo under IWER: ${status}; ${after.depthFrames}/${after.frames} frames with depth; left wrist moved ${moved(20).map((v) => v.toFixed(3))}, right ${moved(21).map((v) => v.toFixed(3))}; ${after.recorded} frames recorded`);
    assert.ok(after.depthFrames > 0, `no depth frame reached the tracker (usage ${after.depthUsage})`);
    // The page says what became of the depth (IWER's room holds no user: no body points is fine).
    assert.match(status, /^depth: (ok|no-body-points — )/);
    assert.ok(miss(moved(20), [0, 0.2, 0]) < 0.03, `left wrist moved ${moved(20)}`);
    assert.ok(miss(moved(21), [0.2, 0, 0]) < 0.03, `right wrist moved ${moved(21)}`);
    assert.ok(after.recorded >= 20, `the recorder kept ${after.recorded} frames`);
    // The page says what a recording holds and where it goes.
    const privacy = await page.textContent('#record-privacy');
    assert.match(privacy, /no camera images/);
    assert.match(privacy, /never leaves the device unless you press Stop \+ download/);
    // The controllers are drawn where they are (grip poses sit a few cm from the target ray).
    for (const [k, at] of [[0, [-0.25, 1.3, -0.3]], [1, [0.45, 1.1, -0.3]]]) {
      assert.ok(after.grips[k] && miss(after.grips[k], at) < 0.1, `controller ${k} drawn at ${after.grips[k]}, expected near ${at}`);
    }

    // The recording as the user downloads it, read back by the project's own reader (the
    // format is web/recorder.js's; `xrmbt data recording` checks every byte of it).
    const [download] = await Promise.all([
      page.waitForEvent('download'),
      page.evaluate(() => document.getElementById('record').click()),
    ]);
    mkdirSync(resolve(root, 'out/e2e'), { recursive: true });
    const file = resolve(root, 'out/e2e/session.xrmbtrec');
    await download.saveAs(file);
    const xrmbt = resolve(root, 'target/release/xrmbt');
    if (existsSync(xrmbt)) {
      const summary = JSON.parse(execFileSync(xrmbt, ['data', 'recording', file], { encoding: 'utf8' }));
      console.log(`recording: ${JSON.stringify(summary)}`);
      assert.ok(summary.frames >= after.recorded, `${summary.frames} frames in the file, ${after.recorded} recorded before`);
      assert.equal(summary.left_tracked, 1);
      assert.equal(summary.right_tracked, 1);
      // Emulated frames come slowly (a few per second here), so only that time advanced.
      assert.ok(summary.duration_s > 0 && summary.rate_hz > 0, `duration ${summary.duration_s} s at ${summary.rate_hz} Hz`);
      assert.ok(Math.abs(summary.first_head_position[1] - 1.6) < 0.05, `head at ${summary.first_head_position}`);
    } else {
      console.log('recording file not read back: target/release/xrmbt is not built');
    }
  }, { viewport: { width: 1024, height: 640 }, before: installHeadset });
});
