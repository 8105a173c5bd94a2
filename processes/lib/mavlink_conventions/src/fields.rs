//! Scaled-integer and time fields at the boundary: degrees as 1e-7 deg, metres as mm, speeds as
//! cm/s (GLOBAL_POSITION_INT, GPS_RAW_INT, HOME_POSITION), and `time_boot_ms` / `time_usec`.
//! Encoding rounds to the nearest step; decoding is exact.

/// Degrees -> 1e-7 degrees (latitude, longitude).
pub fn deg_to_e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

/// 1e-7 degrees -> degrees.
pub fn e7_to_deg(e7: i32) -> f64 {
    e7 as f64 * 1e-7
}

/// Metres -> millimetres (altitudes).
pub fn m_to_mm(m: f64) -> i32 {
    (m * 1e3).round() as i32
}

/// Millimetres -> metres.
pub fn mm_to_m(mm: i32) -> f64 {
    mm as f64 * 1e-3
}

/// m/s -> cm/s (GLOBAL_POSITION_INT velocities).
pub fn m_s_to_cm_s(v_m_s: f32) -> i16 {
    (v_m_s * 100.0).round() as i16
}

/// cm/s -> m/s.
pub fn cm_s_to_m_s(v_cm_s: i16) -> f32 {
    v_cm_s as f32 / 100.0
}

/// `time_boot_ms` of a sender that counts from `boot_ns` (monotonic ns): milliseconds since,
/// wrapping after 49.7 days as the 32-bit field does.
pub fn time_boot_ms(now_ns: u64, boot_ns: u64) -> u32 {
    (now_ns.saturating_sub(boot_ns) / 1_000_000) as u32
}

/// `time_boot_ms` of a sender whose clock is seconds since its boot (the simulator's).
pub fn time_boot_ms_from_s(t_s: f64) -> u32 {
    (t_s * 1000.0) as u32
}

/// `time_usec` (since boot) of a sender whose clock is seconds since its boot.
pub fn time_usec_from_s(t_s: f64) -> u64 {
    (t_s * 1e6) as u64
}

/// A `time_usec` since boot (ODOMETRY) on the `time_boot_ms` scale, to order it with the rest.
pub fn time_usec_to_boot_ms(time_usec: u64) -> u32 {
    (time_usec / 1000) as u32
}

/// Whether `time_boot_ms` `b` is later than `a`, across the 32-bit wrap.
pub fn boot_ms_after(b: u32, a: u32) -> bool {
    let d = b.wrapping_sub(a);
    d != 0 && d < u32::MAX / 2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_fields_round_trip_within_one_step() {
        for deg in [47.397_742_1, -122.0, 0.0, 179.999_999_9] {
            assert!((e7_to_deg(deg_to_e7(deg)) - deg).abs() <= 0.5e-7);
        }
        assert_eq!(deg_to_e7(47.397_742_1), 473_977_421);
        for m in [488.25, -3.0004, 0.0] {
            assert!((mm_to_m(m_to_mm(m)) - m).abs() <= 0.5e-3);
        }
        for v in [1.234_f32, -0.005, 0.0, -12.5] {
            assert!((cm_s_to_m_s(m_s_to_cm_s(v)) - v).abs() <= 0.005 + 1e-6);
        }
        assert_eq!(m_s_to_cm_s(-1.236), -124);
    }

    #[test]
    fn boot_time_counts_milliseconds_and_orders_across_the_wrap() {
        assert_eq!(time_boot_ms(5_000_000_000, 1_000_000_000), 4_000);
        assert_eq!(time_boot_ms(0, 1_000_000_000), 0);
        assert_eq!(time_boot_ms_from_s(12.3456), 12_345);
        assert_eq!(time_usec_from_s(1.5), 1_500_000);
        assert_eq!(time_usec_to_boot_ms(time_usec_from_s(12.3456)), 12_345);
        assert!(boot_ms_after(10, 5));
        assert!(!boot_ms_after(5, 10));
        assert!(!boot_ms_after(5, 5));
        assert!(boot_ms_after(3, u32::MAX - 3), "across the wrap");
    }
}
