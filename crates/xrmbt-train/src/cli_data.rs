//! `xrmbt data …` and `xrmbt demo`.

use std::path::Path;
use xrmbt_sim::motion::{find_clips, load_clip};

/// Value of `--name VALUE` in `args`.
pub fn flag<'a>(args: &[&'a str], name: &str) -> Option<&'a str> {
    args.windows(2).find(|w| w[0] == name).map(|w| w[1])
}

pub fn inspect(file: &str) -> Result<(), String> {
    let clip = load_clip(Path::new(file)).map_err(|e| e.to_string())?;
    println!("{}", serde_json::to_string_pretty(&clip.stats()).map_err(|e| e.to_string())?);
    Ok(())
}

pub fn table(args: &[&str]) -> Result<(), String> {
    let dir = args.first().ok_or("data table needs a folder")?;
    let clips = find_clips(Path::new(dir)).map_err(|e| e.to_string())?;
    let mut out = String::from(
        "| clip | format | subject | action | frames | duration s | height m | foot-floor median cm | max joint speed m/s | bone-length CV max | repaired frames | ok |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut failures = 0;
    for path in &clips {
        let s = match load_clip(path) {
            Ok(c) => c.stats(),
            Err(e) => {
                failures += 1;
                out.push_str(&format!("| {} | error: {e} |\n", path.display()));
                continue;
            }
        };
        let walking = s.action == "walking";
        let ok = (1.45..=2.05).contains(&s.height_m)
            && s.bone_length_cv_max < 0.01
            && s.max_joint_speed_mps < 20.0
            && (!walking || (0.0..=6.0).contains(&s.foot_floor_median_cm));
        failures += usize::from(!ok);
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.3} | {:.1} | {:.2} | {:.5} | {} | {} |\n",
            s.name,
            s.format,
            s.subject,
            s.action,
            s.frames,
            s.duration_s,
            s.height_m,
            s.foot_floor_median_cm,
            s.max_joint_speed_mps,
            s.bone_length_cv_max,
            s.repaired_frames,
            if ok { "yes" } else { "**no**" }
        ));
    }
    out.push_str(&format!("\n{} clips, {} outside the acceptance ranges.\n", clips.len(), failures));
    match flag(args, "--out") {
        Some(p) => std::fs::write(p, &out).map_err(|e| format!("{p}: {e}"))?,
        None => print!("{out}"),
    }
    eprintln!("{} clips, {failures} failing", clips.len());
    Ok(())
}

pub fn render(_args: &[&str]) -> Result<(), String> {
    Err("not yet".into())
}

pub fn build(_args: &[&str]) -> Result<(), String> {
    Err("not yet".into())
}

pub fn demo(_args: &[&str]) -> Result<(), String> {
    Err("not yet".into())
}
