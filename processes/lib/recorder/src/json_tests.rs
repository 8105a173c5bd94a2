//! The JSON form of every topic: exact round trips, only valid slots, errors that name the field.

use super::*;

fn stamp(seq: u64) -> Stamp {
    Stamp {
        seq,
        t_origin_ns: 1_234_567_890_123,
        t_publish_ns: 1_234_567_990_456,
    }
}

fn trajectory() -> Trajectory {
    let mut t = Trajectory::zeroed();
    t.stamp = stamp(7);
    t.t_start_ns = 1_234_600_000_000;
    t.dt_s = 0.1;
    t.n = 3;
    for i in 0..3 {
        let x = i as f64;
        t.pos_enu_m[i] = [0.1 + 0.2 * x, -1e-300, 12345.678901234567];
        t.vel_enu_m_s[i] = [1.0 / 3.0, -0.0, x];
        t.acc_enu_m_s2[i] = [std::f64::consts::PI, 0.0, -x];
        t.yaw_enu_rad[i] = std::f64::consts::E - x;
    }
    t
}

fn detections() -> Detections {
    let mut d = Detections::zeroed();
    d.stamp = stamp(3);
    d.frame_seq = 99;
    d.n = 2;
    for (i, item) in d.items[..2].iter_mut().enumerate() {
        item.bbox = BoxPx {
            x: 10.1 + i as f32,
            y: 20.7,
            w: 33.3,
            h: 0.1,
        };
        item.score = 0.87;
        item.class = ActorKind::Person as u8;
    }
    d
}

fn shot() -> Shot {
    let mut s = Shot::zeroed();
    s.distance_m = 8.0;
    s.phi_rel_rad = 1.2;
    s.theta_rel_rad = 0.3;
    s.sp_x = 0.5;
    s.sp_y = 0.45;
    s.rate = 0.1;
    s.transition_s = 2.0;
    s.motion = ShotMotion::Orbit as u8;
    s
}

/// A valid message of every topic, with awkward numbers where the type allows.
fn samples() -> Vec<AnyMessage> {
    let mut fix = ActorFix::zeroed();
    fix.stamp = stamp(1);
    fix.lat_deg = 47.397_742_123_456_78;
    fix.lon_deg = 8.545_594_987_654_32;
    fix.alt_m = 488.1;
    fix.vel_enu_m_s = [f64::NAN; 3];
    fix.h_acc_m = 2.5;
    fix.v_acc_m = f64::NAN;
    fix.t_module_ms = 4_000_000_000;
    fix.source_system = 42;

    let mut forecast = ActorForecast::zeroed();
    forecast.stamp = stamp(2);
    forecast.t0_ns = 1_234_000_000_000;
    forecast.dt_s = 0.1;
    forecast.n = 2;
    forecast.pos_enu_m[1] = [1.5, 2.25, 0.0];
    forecast.pos_var_m2[1] = [0.01, 0.02, 0.03];

    let mut state = VehicleState::zeroed();
    state.stamp = stamp(4);
    state.pos_enu_m = [1.0, 2.0, 10.000_000_000_000_002];
    state.q_enu_flu = [0.5f64.sqrt(), 0.0, 0.0, 0.5f64.sqrt()];
    state.yaw_enu_rad = std::f64::consts::FRAC_PI_2;
    state.armed = 1;
    state.offboard = 1;
    state.attitude_known = 1;

    let mut shot_msg = shot();
    shot_msg.stamp = stamp(5);
    let mut request = ShotRequest::zeroed();
    request.stamp = stamp(6);
    request.shot = shot();
    request.request_id = u64::MAX;
    request.source = ShotSource::Bridge as u8;

    let mut track = Track::zeroed();
    track.stamp = stamp(8);
    track.bbox = BoxPx {
        x: 1.0,
        y: 2.0,
        w: 3.0,
        h: 4.0,
    };
    track.err_x = -0.125;
    track.status = track_status::TRACKING;

    let mut gimbal = GimbalCmd::zeroed();
    gimbal.stamp = stamp(9);
    gimbal.yaw_rate_rad_s = f32::NAN;
    gimbal.pitch_rate_rad_s = 0.3;

    let mut truth = SimTruth::zeroed();
    truth.stamp = stamp(10);
    truth.t_sim_s = 12.34;
    truth.drone_q_enu_flu = [1.0, 0.0, 0.0, 0.0];
    truth.camera_q_enu_flu = [1.0, 0.0, 0.0, 0.0];
    truth.actor_height_m = 1.8;
    truth.setpoint.count = 5;
    truth.setpoint.rx_ns = 1_234_567_000_000;
    truth.setpoint.pos_enu_m = [1.0, f64::NAN, 3.0];

    let mut stats = StageStats::zeroed();
    stats.stamp = stamp(11);
    stats.process = name("planner");
    stats.pid = 4242;
    stats.uptime_s = 12.5;
    stats.n_series = 2;
    stats.series[0].name = name("cycle");
    stats.series[0].p99_us = 5_000;
    stats.series[1].name = name("e2e.actor_forecast");
    stats.series[1].invalid = 3;
    stats.status = status("waiting for a forecast");

    let mut traj = trajectory();
    traj.hold = 1;

    let mut camera = GimbalState::zeroed();
    camera.stamp = stamp(12);
    camera.q_enu_flu = [0.5_f64.sqrt(), 0.0, 0.5_f64.sqrt(), 0.0];

    let mut sighting = ActorSighting::zeroed();
    sighting.stamp = stamp(13);
    sighting.frame_seq = 77;
    sighting.pos_enu_m = [12.5, -3.25, 0.1];
    sighting.cov_m2 = [[1.0, 0.2, 0.0], [0.2, 0.5, 0.0], [0.0, 0.0, 0.3]];
    sighting.range_m = 14.0;
    sighting.method = SightingMethod::SizeOnly as u8;

    let mut in_view = ActorInView::zeroed();
    in_view.stamp = stamp(14);
    in_view.frame_seq = 78;
    in_view.yaw_rad = -0.3;
    in_view.pitch_rad = 0.05;
    in_view.sigma_rad = 0.02;
    in_view.range_m = 15.5;
    in_view.forecast_age_s = 0.125;
    in_view.x_px = 201.5;
    in_view.y_px = 250.25;
    in_view.sigma_px = 12.5;
    in_view.height_px = 96.0;
    in_view.in_image = 1;

    let mut scan = PointScan::zeroed();
    scan.stamp = stamp(15);
    scan.origin_enu_m = [1.0, -2.5, 4.25];
    scan.max_range_m = 30.0;
    scan.n = 3;
    scan.beam_enu_m[0] = [10.5, 0.25, -4.0];
    scan.beam_enu_m[1] = [0.0, 1.0, 0.5];
    scan.beam_enu_m[2] = [-3.125, 7.0, -4.25];
    scan.returned[..3].copy_from_slice(&[1, 0, 1]);

    let mut update = MapUpdate::zeroed();
    update.stamp = stamp(16);
    update.grid_origin_m = [-40.0, -25.0, -1.0];
    update.voxel_size_m = 0.5;
    update.grid_dims = [261, 131, 53];
    update.truncation_m = 5.0;
    update.n = 2;
    update.blocks[0] = [3, 4, 1];
    update.blocks[1] = [32, 16, 6];
    for (i, v) in update.collision_m[0].iter_mut().enumerate() {
        *v = -5.0 + i as f32 / 64.0;
    }
    update.sight_m[1] = [5.0; shared_types::MAP_BLOCK_VOXELS];
    update.sight_m[1][7] = -0.25;

    vec![
        AnyMessage::Detections(Box::new(detections())),
        AnyMessage::Track(Box::new(track)),
        AnyMessage::GimbalCmd(Box::new(gimbal)),
        AnyMessage::ActorFix(Box::new(fix)),
        AnyMessage::ActorForecast(Box::new(forecast)),
        AnyMessage::VehicleState(Box::new(state)),
        AnyMessage::Shot(Box::new(shot_msg)),
        AnyMessage::ShotRequest(Box::new(request)),
        AnyMessage::Trajectory(Box::new(traj)),
        AnyMessage::GimbalState(Box::new(camera)),
        AnyMessage::ActorSighting(Box::new(sighting)),
        AnyMessage::ActorInView(Box::new(in_view)),
        AnyMessage::PointScan(Box::new(scan)),
        AnyMessage::MapUpdate(Box::new(update)),
        AnyMessage::SimTruth(Box::new(truth)),
        AnyMessage::StageStats(Box::new(stats)),
    ]
}

#[test]
fn every_message_topic_round_trips_through_json_text_exactly() {
    let samples = samples();
    let topics: Vec<&str> = samples.iter().map(|m| m.topic()).collect();
    assert_eq!(
        topics, MESSAGE_TOPICS,
        "a sample of every topic but frames and depth frames"
    );
    assert_eq!(MESSAGE_TOPICS.len(), ALL_TOPICS.len() - 2);
    for m in samples {
        let text = m.to_json().to_string();
        let back = AnyMessage::from_json(m.topic(), &serde_json::from_str(&text).unwrap())
            .unwrap_or_else(|e| panic!("{}: {e}\n{text}", m.topic()));
        // NaN is not equal to itself: compare the text again, and the values where no NaN is.
        assert_eq!(back.to_json().to_string(), text);
        if !text.contains("null") {
            assert_eq!(back, m, "{text}");
        }
        assert_eq!(back.stamp(), m.stamp());
    }
}

#[test]
fn f64_values_keep_every_bit_through_json() {
    let mut t = trajectory();
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    for i in 0..t.n as usize {
        for c in 0..3 {
            // Random bit patterns of finite numbers within the message's limits.
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            t.pos_enu_m[i][c] = if v.is_finite() { v % 1e5 } else { 0.5 };
        }
    }
    let v = encode("trajectory", &t.stamp, &t);
    let back: Trajectory = decode(&serde_json::from_str(&v.to_string()).unwrap()).unwrap();
    for i in 0..t.n as usize {
        for c in 0..3 {
            assert_eq!(back.pos_enu_m[i][c].to_bits(), t.pos_enu_m[i][c].to_bits());
        }
    }
}

#[test]
fn only_valid_slots_are_written() {
    let v = encode("trajectory", &trajectory().stamp, &trajectory());
    assert_eq!(v["n"], 3);
    assert_eq!(v["pos_enu_m"].as_array().unwrap().len(), 3);
    assert_eq!(v["yaw_enu_rad"].as_array().unwrap().len(), 3);
    assert_eq!(v["topic"], "trajectory");
    assert_eq!(v["seq"], 7);
    assert_eq!(v["t_origin_ns"], 1_234_567_890_123u64);
    let d = detections();
    let v = encode("detections", &d.stamp, &d);
    assert_eq!(v["items"].as_array().unwrap().len(), 2);
    assert_eq!(v["items"][0]["bbox"]["w"].as_f64().unwrap() as f32, 33.3);
    assert!(
        v.to_string().len() < 400,
        "two boxes, not 32: {}",
        v.to_string().len()
    );
    assert!(v.get("_pad").is_none());
}

fn error_of(topic: &str, v: Value) -> String {
    AnyMessage::from_json(topic, &v).unwrap_err().to_string()
}

#[test]
fn bad_json_is_refused_with_the_field_named() {
    let good = encode("trajectory", &trajectory().stamp, &trajectory());
    let mut v = good.clone();
    v.as_object_mut().unwrap().remove("dt_s");
    assert_eq!(error_of("trajectory", v), "field 'dt_s': missing");
    let mut v = good.clone();
    v["n"] = Value::from(200);
    assert!(error_of("trajectory", v).contains("field 'pos_enu_m': 200 values"));
    let mut v = good.clone();
    v["pos_enu_m"][1] = serde_json::json!([1.0, "x", 2.0]);
    assert!(error_of("trajectory", v).starts_with("field 'pos_enu_m[1]'"));
    let mut v = good.clone();
    v["pos_enu_m"][2][0] = Value::from(1e9);
    assert_eq!(
        error_of("trajectory", v),
        "invalid message: field 'pos_enu_m': out of range"
    );
    let mut v = good.clone();
    v["topic"] = Value::from("shot");
    assert!(error_of("trajectory", v).contains("field 'topic'"));
    let d = detections();
    let mut v = encode("detections", &d.stamp, &d);
    v["items"][1]["bbox"]["w"] = Value::from("wide");
    assert_eq!(
        error_of("detections", v),
        "field 'items[1].bbox.w': expected a number or null"
    );
    let mut v = encode("detections", &d.stamp, &d);
    v["n"] = Value::from(3);
    assert!(error_of("detections", v).contains("field 'items': expected 3 values"));
    assert_eq!(
        error_of("detections", Value::from(3)),
        "expected a JSON object"
    );
    assert_eq!(error_of("nope", good), "unknown topic 'nope'");
    let mut v = encode("shot", &stamp(1), &shot());
    v["motion"] = Value::from(9);
    assert!(error_of("shot", v).contains("field 'motion'"));
    let mut v = encode("shot", &stamp(1), &shot());
    v["motion"] = Value::from(-1);
    assert_eq!(
        error_of("shot", v),
        "field 'motion': expected a whole number 0..=255"
    );
}

#[test]
fn a_client_request_needs_no_envelope() {
    let v = serde_json::json!({
        "shot": encode("shot", &stamp(0), &shot()),
        "request_id": 12,
        "source": 1,
    });
    let r: ShotRequest = decode(&v).unwrap();
    assert_eq!(r.stamp, Stamp::default());
    assert_eq!(r.request_id, 12);
    assert_eq!(r.shot.distance_m, 8.0);
}

#[test]
fn a_shift_moves_every_absolute_time_but_not_absent_ones() {
    let mut m = AnyMessage::Trajectory(Box::new(trajectory()));
    m.shift_times(-1_000);
    let AnyMessage::Trajectory(t) = &m else {
        unreachable!()
    };
    assert_eq!(t.t_start_ns, 1_234_600_000_000 - 1_000);
    assert_eq!(t.stamp.t_origin_ns, 1_234_567_890_123 - 1_000);
    let mut truth = SimTruth::zeroed();
    truth.setpoint.rx_ns = 0;
    shift_times(&mut truth, 5);
    assert_eq!(truth.setpoint.rx_ns, 0, "0 means no setpoint yet");
}

#[test]
fn every_topic_has_a_schema_naming_its_fields() {
    for topic in MESSAGE_TOPICS {
        let s = schema_of(topic).unwrap();
        assert_eq!(s["type"], "object");
        assert!(s["properties"]["t_origin_ns"].is_object(), "{topic}");
    }
    let s = schema_of("detections").unwrap();
    assert!(s["properties"]["items"]["items"]["properties"]["bbox"]["properties"]["w"].is_object());
    assert!(schema_of("frames").is_none());
    let h = FrameHeader {
        width: 640,
        ..Default::default()
    };
    assert_eq!(frame_header_json(&h)["width"], 640);
    assert!(schema_of("depth_frames").is_none());
    let d = DepthFrameHeader {
        depth_unit_m: 0.001,
        q_flu_optical: [0.5, -0.5, 0.5, -0.5],
        ..Default::default()
    };
    let j = depth_frame_header_json(&d);
    assert_eq!(j["topic"], "depth_frames");
    assert_eq!(j["depth_unit_m"], 0.001);
    assert_eq!(j["q_flu_optical"][3], -0.5);
}

/// Writes a distinct value into every field it visits: the walk, not a hand-written sample,
/// decides what is filled, so a new field is covered the day it is declared.
#[derive(Default)]
struct Fill(u64);

impl Fill {
    fn next(&mut self) -> u64 {
        self.0 += 1;
        self.0
    }
    fn real(&mut self) -> f64 {
        self.next() as f64 * 0.25 + 0.5
    }
}

impl Visitor for Fill {
    fn u64(&mut self, _: &'static str, v: &mut u64) -> Visit {
        *v = (1 << 40) + self.next();
        Ok(())
    }
    fn u32(&mut self, _: &'static str, v: &mut u32) -> Visit {
        *v = self.next() as u32 + 1;
        Ok(())
    }
    fn u8(&mut self, _: &'static str, v: &mut u8) -> Visit {
        *v = (self.next() % 250) as u8 + 1;
        Ok(())
    }
    fn f64(&mut self, _: &'static str, v: &mut f64) -> Visit {
        *v = self.real();
        Ok(())
    }
    fn f32(&mut self, _: &'static str, v: &mut f32) -> Visit {
        *v = self.real() as f32;
        Ok(())
    }
    fn f64s(&mut self, _: &'static str, v: &mut [f64]) -> Visit {
        v.iter_mut().for_each(|x| *x = self.real());
        Ok(())
    }
    fn f32s(&mut self, _: &'static str, v: &mut [f32]) -> Visit {
        v.iter_mut().for_each(|x| *x = self.real() as f32);
        Ok(())
    }
    fn rows3(&mut self, _: &'static str, rows: &mut [[f64; 3]], n: u32) -> Visit {
        let n = (n as usize).min(rows.len());
        rows[..n]
            .iter_mut()
            .flatten()
            .for_each(|x| *x = self.real());
        Ok(())
    }
    fn rows1(&mut self, _: &'static str, rows: &mut [f64], n: u32) -> Visit {
        let n = (n as usize).min(rows.len());
        rows[..n].iter_mut().for_each(|x| *x = self.real());
        Ok(())
    }
    fn text(&mut self, _: &'static str, v: &mut [u8]) -> Visit {
        let s = format!("t{}", self.next());
        v[..s.len()].copy_from_slice(s.as_bytes());
        Ok(())
    }
    fn object(
        &mut self,
        _: &'static str,
        inner: &mut dyn FnMut(&mut dyn Visitor) -> Visit,
    ) -> Visit {
        inner(self)
    }
    fn list(
        &mut self,
        _: &'static str,
        _: &'static str,
        count: &mut u32,
        capacity: usize,
        item: &mut dyn FnMut(usize, &mut dyn Visitor) -> Visit,
    ) -> Visit {
        *count = capacity.min(3) as u32;
        (0..*count as usize).try_for_each(|i| item(i, self))
    }
}

/// Fills `msg` through its field walk, checks that every field of its table but the stamp and
/// padding got a value, and that all of them come back from JSON text.
fn survives<T: Fields + Copy + PartialEq + std::fmt::Debug>(topic: &str, empty: T) {
    let mut msg = empty;
    msg.fields(&mut Fill::default()).unwrap();
    // SAFETY: every `message!` struct is repr(C) plain numbers with explicit padding and no gap
    // (shared_types' table test), so all of its bytes are initialised.
    let bytes = unsafe {
        std::slice::from_raw_parts(&msg as *const T as *const u8, std::mem::size_of::<T>())
    };
    for f in T::FIELDS {
        let filled = bytes[f.offset..f.offset + f.size].iter().any(|&b| b != 0);
        let walked = !matches!(
            f.kind,
            shared_types::fields::FieldKind::Stamp | shared_types::fields::FieldKind::Padding
        );
        assert_eq!(filled, walked, "{topic}.{} ({:?})", f.name, f.kind);
    }
    let text = encode(topic, &Stamp::default(), &msg).to_string();
    let mut back = empty;
    decode_fields(&serde_json::from_str(&text).unwrap(), &mut back)
        .unwrap_or_else(|e| panic!("{topic}: {e}\n{text}"));
    assert_eq!(back, msg, "{topic}: {text}");
}

macro_rules! every_topic_survives {
    (FRAMES: $f:ident, $fty:ident, $($fx:expr),*; $fdoc:literal;
     DEPTH_FRAMES: $d:ident, $dty:ident, $($dx:expr),*; $ddoc:literal;
     $($c:ident: $name:ident, $ty:ident, $($x:expr),*; $doc:literal;)*) => {
        survives(stringify!($f), $fty::default());
        survives(stringify!($d), $dty::default());
        $(survives(stringify!($name), <$ty as Message>::zeroed());)*
    };
}

#[test]
fn every_field_of_every_message_survives_a_json_round_trip() {
    shared_types::for_each_topic!(every_topic_survives);
}
