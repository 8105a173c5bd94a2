//! The generated tables: type names as on the wire, fingerprints as stated, tables that cover
//! every byte.

use crate::fields::{FieldKind, Fields};
use crate::*;
use iceoryx2::prelude::ZeroCopySend;

/// Runs `$check::<T>(name)` for every `message!` struct.
macro_rules! for_each_struct {
    ($check:ident) => {
        $check::<Stamp>("Stamp");
        $check::<ActorFix>("ActorFix");
        $check::<ActorForecast>("ActorForecast");
        $check::<VehicleState>("VehicleState");
        $check::<Shot>("Shot");
        $check::<ShotRequest>("ShotRequest");
        $check::<Trajectory>("Trajectory");
        $check::<SimTruth>("SimTruth");
        $check::<SetpointSeen>("SetpointSeen");
        $check::<GimbalState>("GimbalState");
        $check::<ActorSighting>("ActorSighting");
        $check::<BoxPx>("BoxPx");
        $check::<Detection>("Detection");
        $check::<Detections>("Detections");
        $check::<Track>("Track");
        $check::<GimbalCmd>("GimbalCmd");
        $check::<ActorInView>("ActorInView");
        $check::<PointScan>("PointScan");
        $check::<MapUpdate>("MapUpdate");
        $check::<LatencySeries>("LatencySeries");
        $check::<StageStats>("StageStats");
        $check::<StageCounter>("StageCounter");
        $check::<FrameHeader>("FrameHeader");
        $check::<DepthFrameHeader>("DepthFrameHeader");
    };
}

/// The type name iceoryx2 matches services by, as it was before the names were generated:
/// processes built before and after still talk.
fn type_name_of<T: Fields + ZeroCopySend>(name: &str) {
    // SAFETY: `type_name` only returns a static string.
    let built = unsafe { <T as ZeroCopySend>::type_name() };
    let stated = WIRE_NAMES
        .iter()
        .find(|w| w.contains(&format!(".{name}.v")));
    assert_eq!(Some(&built), stated, "{name}");
    assert!(built.ends_with(&format!(".v{}", T::VERSION)), "{built}");
}

const WIRE_NAMES: &[&str] = &[
    "cinepilot.ActorFix.v1",
    "cinepilot.ActorForecast.v2",
    "cinepilot.VehicleState.v2",
    "cinepilot.Shot.v1",
    "cinepilot.ShotRequest.v1",
    "cinepilot.Trajectory.v1",
    "cinepilot.SimTruth.v3",
    "cinepilot.SetpointSeen.v1",
    "cinepilot.GimbalState.v1",
    "cinepilot.ActorSighting.v1",
    "cinepilot.BoxPx.v1",
    "cinepilot.Detection.v1",
    "cinepilot.Detections.v1",
    "cinepilot.Track.v1",
    "cinepilot.GimbalCmd.v1",
    "cinepilot.ActorInView.v1",
    "cinepilot.PointScan.v1",
    "cinepilot.MapUpdate.v1",
    "cinepilot.LatencySeries.v1",
    "cinepilot.StageStats.v3",
    "cinepilot.StageCounter.v1",
    "cinepilot.FrameHeader.v1",
    "cinepilot.DepthFrameHeader.v1",
    "cinepilot.Stamp.v1",
];

#[test]
fn type_names_are_built_from_name_and_version_and_match_the_wire() {
    for_each_struct!(type_name_of);
}

/// The table covers every byte of the struct, in order, with no hidden padding; padding is
/// called `_pad`, the stamp comes first, and every count a field names is a field before it.
fn table_of<T: Fields>(name: &str) {
    let mut end = 0;
    for (i, f) in T::FIELDS.iter().enumerate() {
        assert_eq!(f.offset, end, "{name}.{}: a gap before it", f.name);
        end += f.size;
        let earlier = |n: &str| T::FIELDS[..i].iter().any(|g| g.name == n);
        match f.kind {
            FieldKind::Padding => assert!(f.name.starts_with("_pad"), "{name}.{}", f.name),
            FieldKind::Stamp => assert_eq!((i, f.name), (0, "stamp"), "{name}"),
            FieldKind::Rows { count }
            | FieldKind::List { count }
            | FieldKind::Zip { count, .. } => {
                assert!(earlier(count), "{name}.{}: count '{count}'", f.name)
            }
            _ => assert!(!f.name.starts_with("_pad"), "{name}.{} is walked", f.name),
        }
    }
    assert_eq!(end, core::mem::size_of::<T>(), "{name}: padding at the end");
}

#[test]
fn every_table_covers_its_struct_byte_for_byte() {
    for_each_struct!(table_of);
}

#[test]
fn the_fingerprint_covers_offsets_and_element_types() {
    use crate::fields::{layout_field, layout_start, FieldType};
    let base = layout_start(16, 8);
    let a = layout_field(base, 0, 8, <f64 as FieldType>::TAG);
    assert_ne!(
        a,
        layout_field(base, 0, 8, <u64 as FieldType>::TAG),
        "f64 -> u64"
    );
    assert_ne!(
        a,
        layout_field(base, 8, 8, <f64 as FieldType>::TAG),
        "moved"
    );
    assert_ne!(
        <[f32; 3] as FieldType>::TAG,
        <[f32; 4] as FieldType>::TAG,
        "longer"
    );
    assert_ne!(<Detection as FieldType>::TAG, <BoxPx as FieldType>::TAG);
    let v = VehicleState::FIELDS;
    assert_eq!(v.last().map(|f| (f.name, f.offset)), Some(("_pad", 116)));
}
