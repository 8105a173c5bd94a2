//! What every bus message must be able to say about itself.

use crate::time::Stamp;
use crate::topics::TopicSpec;
use core::fmt;
use iceoryx2::prelude::ZeroCopySend;

/// Why a received message was rejected: the field and what is wrong with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Invalid {
    pub field: &'static str,
    pub reason: &'static str,
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "field '{}': {}", self.field, self.reason)
    }
}

impl std::error::Error for Invalid {}

/// A type that travels on one fixed topic; implemented for every row of the topic table
/// ([`crate::for_each_topic!`]), nowhere else.
pub trait Topic {
    /// The service this type is published on.
    const TOPIC: TopicSpec;
}

/// A message that crosses process boundaries on a fixed topic.
pub trait Message: Topic + fmt::Debug + Copy + ZeroCopySend + 'static {
    fn stamp(&self) -> &Stamp;
    fn stamp_mut(&mut self) -> &mut Stamp;
    /// Finite numbers and sane ranges; receivers drop (and count) what fails.
    fn validate(&self) -> Result<(), Invalid>;
    /// A zeroed message, the starting point for a publisher writing in place.
    fn zeroed() -> Self;
}

/// `Err` naming `field` unless `v` is finite.
pub fn finite(field: &'static str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Invalid {
            field,
            reason: "not a finite number",
        })
    }
}

/// `Err` naming `field` unless `v` is finite and within `[lo, hi]`.
pub fn in_range(field: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    finite(field, v)?;
    if v < lo || v > hi {
        return Err(Invalid {
            field,
            reason: "out of range",
        });
    }
    Ok(())
}

/// Every component finite and within `[-limit, limit]`.
pub fn vec3(field: &'static str, v: &[f64; 3], limit: f64) -> Result<(), Invalid> {
    for c in v {
        in_range(field, *c, -limit, limit)?;
    }
    Ok(())
}

/// `Err` unless `n <= max`.
pub fn count(field: &'static str, n: u32, max: usize) -> Result<(), Invalid> {
    if n as usize > max {
        return Err(Invalid {
            field,
            reason: "count exceeds capacity",
        });
    }
    Ok(())
}

/// Largest coordinate accepted anywhere in the local ENU frame [m]: 100 km from the origin.
pub const MAX_LOCAL_M: f64 = 100_000.0;
/// Largest speed accepted for the drone or the actor [m/s] (a fast car, with margin).
pub const MAX_SPEED_M_S: f64 = 100.0;
/// Largest acceleration accepted [m/s^2].
pub const MAX_ACCEL_M_S2: f64 = 100.0;

/// Implements the `Message` boilerplate (stamp accessors, zeroed) for a flat message type.
#[macro_export]
macro_rules! message_common {
    () => {
        fn stamp(&self) -> &$crate::Stamp {
            &self.stamp
        }
        fn stamp_mut(&mut self) -> &mut $crate::Stamp {
            &mut self.stamp
        }
        fn zeroed() -> Self {
            // SAFETY: every message is repr(C) plain data of integers, floats, bools-as-u8 and
            // arrays of them, for which all-zero bytes are a valid value.
            unsafe { core::mem::zeroed() }
        }
    };
}
