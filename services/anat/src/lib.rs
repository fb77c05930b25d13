//! ANAT serial link (SPEC §9): the wire format, the host-side reply decoder
//! (positions, turns, SVF velocity, plausibility, stuck-encoder detection),
//! and a virtual ANAT device with fault injection. Pure: bytes in, numbers
//! out, time an argument — no I/O, no clock, no files. The pseudo-terminal and
//! the device's process are `nm-anat-device`; the host transport over a serial
//! port is the ANAT plant's (`nm_plant_anat::link`).
//!
//! # Frame layout (defaults; every field is per-joint configuration)
//!
//! RS-485, 115200 baud, 8N1 (10 bit times per byte). `n` cards, 1 ≤ n ≤ 8
//! (the ANAT has 5), card 1 first.
//!
//! Host → cards, once per period, `1 + n` bytes:
//!
//! ```text
//! byte 0      '=' (0x3D) start byte
//! byte 1..=n  PWM of card j: u saturated to ±effort_limit,
//!             p = round(u / effort_limit · 127) ∈ −127..=127,
//!             sent as p + 128 ∈ 1..=255 ("offset"): never 0x00,
//!             which the card's null-terminated FIFO would stop at
//!             ("signed", i8 two's complement, is refused)
//! ```
//!
//! Cards → host, `5 n` bytes, no start byte, card j at offset `5 (j − 1)`:
//!
//! ```text
//! bytes 0..3  encoder count, 24 bits, MSB first ("big", default) or "little"
//!               rotative:  signed two's complement c, q = zero + c · resolution
//!               prismatic: count within one screw turn, c = raw mod counts_per_turn
//!                          (default 500 = 5 mm lead at 10 µm); the host counts
//!                          turns t and q = zero + (t · counts_per_turn + c) · resolution
//! bytes 3..5  current word, 16 bits, low byte first ("little", default) or "big"
//!               bits 0..=11  ADC a, 2048 = 0 A, i = (a − 2048) · amps_per_count (0.01 A)
//!               bits 12..=13 reserved, must be 0
//!               bit 14       lower limit switch tripped
//!               bit 15       upper limit switch tripped
//! ```
//!
//! A card reply is bad (plausibility) if the reserved bits are set, the
//! position is outside the joint range widened by 20 % of the range on each
//! side, or it jumps from the last good position by more than `max_step` per
//! period since that reading (default `3 · velocity_limit · T + 10 · resolution`).
//! A reply of the wrong length makes the whole period bad.
//!
//! Timing: the reply to command `u_k` is the state at the next sampling
//! instant `(k + 1) T` (the device applies `u_k` for one period, then answers).
//!
//! Modules: [`wire`] (bytes ↔ numbers), [`filter`] (state-variable filter),
//! [`decoder`] (host), [`device`] (virtual ANAT).

#![forbid(unsafe_code)]
#![warn(missing_docs)]
// `!(x > 0.0)` is deliberate: it is true for NaN, so a NaN is refused.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod decoder;
pub mod device;
pub mod filter;
pub mod wire;

pub use decoder::{DecoderConfig, LinkFault, PeriodOutcome, ReplyDecoder};
pub use device::{exchange_time, line_time, Fault, FaultConfig, FrameAction, Framer, InjectedCounts, VirtualAnat};
pub use filter::{Discrete, Svf, SvfConfig};
pub use wire::{
    decode_card, decode_pwm, encode_card, encode_command, encode_pwm, ByteOrder, CardReading, JointKind, JointWire,
    JointWireOverrides, PwmMapping, WireError, CARD_BYTES, MAX_CARDS, PWM_ZERO, START_BYTE,
};
