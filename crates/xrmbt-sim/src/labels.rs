//! Subject and action labels: CMU's own `cmu_descriptions.csv` (found in the clip's folder
//! or any folder above it) for CMU trials, the file name for DeepMimic clips.

use std::path::Path;

pub struct ClipInfo {
    pub subject: String,
    pub description: String,
}

/// Subject and trial numbers from CMU-style names: `02_01`, `005_12`.
fn cmu_ids(stem: &str) -> Option<(u32, u32)> {
    let (s, t) = stem.split_once('_')?;
    Some((s.parse().ok()?, t.parse().ok()?))
}

fn find_descriptions(path: &Path) -> Option<std::path::PathBuf> {
    if let Ok(p) = std::env::var("XRMBT_CMU_DESCRIPTIONS") {
        return Some(p.into());
    }
    path.ancestors()
        .skip(1)
        .map(|d| d.join("cmu_descriptions.csv"))
        .find(|p| p.is_file())
}

/// One CSV field list, honouring double quotes.
fn csv_fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

fn cmu_description(csv: &Path, subject: u32, trial: u32) -> Option<String> {
    let text = std::fs::read_to_string(csv).ok()?;
    text.lines().skip(1).find_map(|line| {
        let f = csv_fields(line);
        let (s, t) = (
            f.first()?.trim().parse::<u32>().ok()?,
            f.get(1)?.trim().parse::<u32>().ok()?,
        );
        (s == subject && t == trial).then(|| f.get(2).cloned().unwrap_or_default())
    })
}

pub fn label_for(path: &Path) -> ClipInfo {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    if let Some(name) = stem.strip_prefix("humanoid3d_") {
        return ClipInfo {
            subject: "deepmimic".into(),
            description: name.replace('_', " "),
        };
    }
    match cmu_ids(&stem) {
        Some((s, t)) => {
            let description = find_descriptions(path)
                .and_then(|csv| cmu_description(&csv, s, t))
                .unwrap_or_else(|| "unknown".into());
            ClipInfo {
                subject: format!("cmu_{s:02}"),
                description,
            }
        }
        None => ClipInfo {
            subject: stem.clone(),
            description: "unknown".into(),
        },
    }
}

/// Coarse action class of a description, for the per-action tables (first match wins).
pub fn action_class(description: &str) -> &'static str {
    let d = description.to_ascii_lowercase();
    let has = |words: &[&str]| words.iter().any(|w| d.contains(w));
    if has(&["dance", "ballet", "pirouette", "spin"]) {
        "dance"
    } else if has(&["kick"]) {
        "kicking"
    } else if has(&["basketball", "sword", "punch", "strike", "box"]) {
        "sports"
    } else if has(&["uneven terrain"]) {
        "terrain"
    } else if has(&["climb"]) {
        "climbing"
    } else if has(&["jump", "flip"]) {
        "jumping"
    } else if has(&["cartwheel", "roll", "getup", "get up", "crawl"]) {
        "acrobatics"
    } else if has(&["run", "jog"]) {
        "running"
    } else if has(&["walk"]) {
        "walking"
    } else {
        "other"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_and_csv() {
        assert_eq!(action_class("walk on uneven terrain"), "terrain");
        assert_eq!(action_class("walk"), "walking");
        assert_eq!(action_class("stealthy walk"), "walking");
        assert_eq!(action_class("basketball - forward dribble"), "sports");
        assert_eq!(action_class("dance - small jetes, pirouette"), "dance");
        assert_eq!(
            action_class("playground - forward jumps, turn around"),
            "jumping"
        );
        assert_eq!(action_class("run/jog"), "running");
        assert_eq!(action_class("getup facedown"), "acrobatics");
        assert_eq!(
            csv_fields(r#"1,2,"a, b",120"#),
            vec!["1", "2", "a, b", "120"]
        );
        assert_eq!(cmu_ids("005_12"), Some((5, 12)));
        assert_eq!(cmu_ids("humanoid3d_walk"), None);
    }
}
