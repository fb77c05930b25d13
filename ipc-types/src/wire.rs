//! The per-tick payloads as bytes, for the links between hosts (the Zenoh
//! bridge, docs/distributed.md): fixed size, little-endian, field by field
//! (no unsafe byte views, no padding questions), with the payload's iceoryx2
//! type name checked by its length and a leading tag.
//!
//! Encoding writes into a caller's fixed buffer and decoding reads from a
//! slice: nothing allocates.

use crate::{JointCommand, JointState, MeshEvent, ReferenceWindow};

/// A payload that crosses hosts.
pub trait Wire: Sized {
    /// Encoded length in bytes (the tag included).
    const LEN: usize;
    /// First byte of an encoding: which payload it is.
    const TAG: u8;
    /// Write `self` into `out[..Self::LEN]`.
    fn encode(&self, out: &mut [u8]);
    /// Read one from `b`; None if `b` is not exactly one of these.
    fn decode(b: &[u8]) -> Option<Self>;
}

/// Writes fields in order after the tag.
struct Put<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl<'a> Put<'a> {
    fn new(out: &'a mut [u8], tag: u8) -> Self {
        out[0] = tag;
        Self { out, at: 1 }
    }
    fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.out[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        // to_bits: NaN payloads cross unchanged (bit-identical lockstep).
        self.u64(v.to_bits())
    }
}

/// Reads fields in order after the tag.
struct Get<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Get<'a> {
    fn new<T: Wire>(b: &'a [u8]) -> Option<Self> {
        (b.len() == T::LEN && b[0] == T::TAG).then_some(Self { b, at: 1 })
    }
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let v = self.b[self.at..self.at + N].try_into().expect("length checked in new");
        self.at += N;
        v
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }
}

impl Wire for JointState {
    const LEN: usize = 1 + 8 + 5 * 8 + 2 * 4;
    const TAG: u8 = 1;
    fn encode(&self, out: &mut [u8]) {
        Put::new(out, Self::TAG)
            .u64(self.tick)
            .f64(self.time)
            .f64(self.q)
            .f64(self.dq)
            .f64(self.u_applied)
            .f64(self.period)
            .u32(self.joint)
            .u32(self.flags);
    }
    fn decode(b: &[u8]) -> Option<Self> {
        let mut g = Get::new::<Self>(b)?;
        Some(Self {
            tick: g.u64(),
            time: g.f64(),
            q: g.f64(),
            dq: g.f64(),
            u_applied: g.f64(),
            period: g.f64(),
            joint: g.u32(),
            flags: g.u32(),
        })
    }
}

impl Wire for JointCommand {
    const LEN: usize = 1 + 8 + 7 * 8 + 2 * 4;
    const TAG: u8 = 2;
    fn encode(&self, out: &mut [u8]) {
        Put::new(out, Self::TAG)
            .u64(self.tick)
            .f64(self.u)
            .f64(self.chi1)
            .f64(self.chi2)
            .f64(self.ident_error)
            .f64(self.surface)
            .f64(self.trace_p)
            .f64(self.weight_norm)
            .u32(self.joint)
            .u32(self.status);
    }
    fn decode(b: &[u8]) -> Option<Self> {
        let mut g = Get::new::<Self>(b)?;
        Some(Self {
            tick: g.u64(),
            u: g.f64(),
            chi1: g.f64(),
            chi2: g.f64(),
            ident_error: g.f64(),
            surface: g.f64(),
            trace_p: g.f64(),
            weight_norm: g.f64(),
            joint: g.u32(),
            status: g.u32(),
        })
    }
}

impl Wire for ReferenceWindow {
    const LEN: usize = 1 + 8 + 3 * 8 + 2 * 4;
    const TAG: u8 = 3;
    fn encode(&self, out: &mut [u8]) {
        Put::new(out, Self::TAG)
            .u64(self.tick)
            .f64(self.x1d[0])
            .f64(self.x1d[1])
            .f64(self.x1d[2])
            .u32(self.joint)
            .u32(self.revision);
    }
    fn decode(b: &[u8]) -> Option<Self> {
        let mut g = Get::new::<Self>(b)?;
        Some(Self { tick: g.u64(), x1d: [g.f64(), g.f64(), g.f64()], joint: g.u32(), revision: g.u32() })
    }
}

impl Wire for MeshEvent {
    const LEN: usize = 1 + 8 + 2 * 4 + 8 + 2 * 4;
    const TAG: u8 = 4;
    fn encode(&self, out: &mut [u8]) {
        Put::new(out, Self::TAG)
            .u64(self.tick)
            .u32(self.kind)
            .u32(self.joint)
            .f64(self.value)
            .u32(self.detail)
            .u32(self._reserved);
    }
    fn decode(b: &[u8]) -> Option<Self> {
        let mut g = Get::new::<Self>(b)?;
        Some(Self { tick: g.u64(), kind: g.u32(), joint: g.u32(), value: g.f64(), detail: g.u32(), _reserved: g.u32() })
    }
}

/// The largest encoding: a buffer this long holds any [`Wire`] payload.
pub const MAX_LEN: usize = JointCommand::LEN;

#[cfg(test)]
mod tests {
    use super::*;

    fn round<T: Wire + PartialEq + std::fmt::Debug>(v: T) {
        let mut b = [0u8; MAX_LEN];
        v.encode(&mut b[..T::LEN]);
        assert_eq!(T::decode(&b[..T::LEN]).as_ref(), Some(&v));
        assert!(T::decode(&b[..T::LEN - 1]).is_none(), "a short buffer is refused");
        b[0] ^= 0xff;
        assert!(T::decode(&b[..T::LEN]).is_none(), "another payload's tag is refused");
    }

    #[test]
    fn every_payload_crosses_bit_for_bit_and_a_wrong_one_is_refused() {
        round(JointState {
            tick: u64::MAX - 3,
            time: 1.25,
            q: -0.1,
            dq: 3e-300,
            u_applied: -2.5,
            period: 0.0025,
            joint: 7,
            flags: 3,
        });
        round(JointCommand {
            chi1: 0.1,
            chi2: 0.2,
            ident_error: 0.4,
            surface: 0.5,
            trace_p: 1e9,
            weight_norm: 2.0,
            status: 1,
            ..JointCommand::torque(42, 2, -7.5)
        });
        round(ReferenceWindow { tick: 9, x1d: [0.1, 0.2, -0.3], joint: 1, revision: 7 });
        round(MeshEvent { detail: 4, ..MeshEvent::new(5, 9, 2, 0.3) });
        for len in [JointState::LEN, JointCommand::LEN, ReferenceWindow::LEN, MeshEvent::LEN] {
            assert!(len <= MAX_LEN);
        }
        // NaN payload bits survive (the diagnostics of a torque-only command).
        let mut b = [0u8; MAX_LEN];
        JointCommand::torque(1, 1, 0.0).encode(&mut b);
        let c = JointCommand::decode(&b[..JointCommand::LEN]).unwrap();
        assert_eq!(c.chi1.to_bits(), f64::NAN.to_bits());
    }
}
