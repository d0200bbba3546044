//! Imports every clip of the shared motion-capture set and checks it against the
//! acceptance ranges. Skips (with a message) where `../shared/data/mocap` is absent.

mod common;

use common::mocap_dir;
use xrmbt_sim::motion::{find_clips, load_clip};

#[test]
fn every_clip_is_a_plausible_subject_on_the_floor() {
    let Some(dir) = mocap_dir() else { return };
    let clips = find_clips(&dir).unwrap();
    assert!(clips.len() >= 170, "found only {} clips", clips.len());
    let mut formats = std::collections::BTreeSet::new();
    for path in clips {
        let clip = load_clip(&path).unwrap_or_else(|e| panic!("{e}"));
        let s = clip.stats();
        formats.insert(s.format);
        let name = path.display();
        assert_eq!(s.fps, 60.0);
        assert!(
            (1.45..=2.05).contains(&s.height_m),
            "{name}: height {}",
            s.height_m
        );
        assert!(
            s.bone_length_cv_max < 0.01,
            "{name}: bone CV {}",
            s.bone_length_cv_max
        );
        assert!(
            s.max_joint_speed_mps < 20.0,
            "{name}: speed {}",
            s.max_joint_speed_mps
        );
        assert!(s.action != "other" || !s.description.is_empty());
        if s.action == "walking" {
            assert!(
                (0.0..=6.0).contains(&s.foot_floor_median_cm),
                "{name}: feet {}",
                s.foot_floor_median_cm
            );
        }
        // Facing: in the first frame the subject's left hip is at −X relative to the right
        // hip once turned by the pelvis yaw — i.e. the rest convention held through import.
        let rest = clip.skeleton.rest_positions(Default::default());
        assert!(
            rest[1].x < rest[2].x && rest[16].x < rest[17].x,
            "{name}: left/right"
        );
        assert!(
            rest[15].y > rest[12].y && rest[12].y > rest[0].y,
            "{name}: upright"
        );
    }
    assert_eq!(formats.len(), 3);
}

#[test]
fn mirroring_swaps_sides_and_keeps_the_checks() {
    let Some(dir) = mocap_dir() else { return };
    let clip = load_clip(&dir.join("cmu_asfamc/02/02_01.amc")).unwrap();
    let m = clip.mirrored();
    for t in [0, clip.frames() / 2] {
        let (a, b) = (clip.pose(t).positions, m.pose(t).positions);
        for j in 0..22 {
            let o = a[xrmbt_core::skeleton::MIRROR[j]];
            assert!((b[j] - xrmbt_core::glam::Vec3::new(-o.x, o.y, o.z)).length() < 1e-4);
        }
    }
    let (s, ms) = (clip.stats(), m.stats());
    assert!((s.height_m - ms.height_m).abs() < 1e-4);
    assert!((s.foot_floor_median_cm - ms.foot_floor_median_cm).abs() < 1e-2);
}

/// The hierarchy-aware mapping attaches every rig the name mapping could map (the iClone
/// clips) exactly as the name mapping does, so their import is unchanged; the Daz rigs, which
/// the names alone cannot map, drop their prepended T-pose frame and the one after it.
#[test]
fn every_bvh_rig_maps_as_by_name_where_names_suffice() {
    let Some(dir) = mocap_dir() else { return };
    let mut by_name = 0;
    let mut daz = 0;
    for path in find_clips(&dir).unwrap() {
        if path.extension().is_none_or(|e| e != "bvh") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let parsed = xrmbt_sim::bvh::parse(&path, &text).unwrap();
        let (source, attach) = xrmbt_sim::bvh::to_source(&path, &parsed).unwrap();
        match xrmbt_sim::retarget::map_by_name(&source.names) {
            Ok(names) => {
                assert_eq!(attach, names, "{}", path.display());
                by_name += 1;
            }
            Err(_) => {
                assert_eq!(
                    source.frames.len() + 2,
                    parsed.values.len(),
                    "{}: the T-pose frame and the one blended from it are dropped",
                    path.display()
                );
                daz += 1;
            }
        }
    }
    assert!(by_name >= 40 && daz >= 80, "{by_name} by name, {daz} Daz");
}

#[test]
fn the_clean_captures_standing_feet_stay_and_the_daz_conversions_jitter() {
    let Some(dir) = mocap_dir() else { return };
    let speed = |clip: &str| {
        load_clip(&dir.join(clip))
            .unwrap_or_else(|e| panic!("{e}"))
            .stats()
            .stance_foot_speed_mps
    };
    // The test subjects' walks (ASF/AMC, iClone) and DeepMimic's: a standing foot stays put.
    for clip in [
        "cmu_asfamc/02/02_01.amc",
        "cmu_bvh_iclone/007/007_04.bvh",
        "deepmimic/humanoid3d_walk.txt",
    ] {
        assert!(speed(clip) < 0.15, "{clip}: {}", speed(clip));
    }
    // The Daz-friendly walks' feet move while they stand (docs/DATA.md, "Standing feet").
    for clip in ["cmu_bvh_daz/08/08_04.bvh", "cmu_bvh_daz/12/12_01.bvh"] {
        assert!(speed(clip) > 0.2, "{clip}: {}", speed(clip));
    }
}
